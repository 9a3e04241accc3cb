// quadgs pilot script: gamepad (W3C Gamepad API), on-screen stick, held keys.
// Runs in the dashboard page (installed by quadgs.groundstation.pilot_panel) and sends what the
// pilot asks for to the station's pilot websocket (quadgs.groundstation.pilot_socket) as JSON.
// Mapping, deadband, expo and rates are the browser's, kept per pad id in localStorage.
(() => {
  const cfg = window.__quadgsPilotCfg;
  const root = document.getElementById("quadgs-pilot");
  if (!cfg || !root || root.dataset.token === cfg.token) return;
  root.dataset.token = cfg.token;
  if (window.__quadgsPilotStop) window.__quadgsPilotStop();

  const POLL_MS = 20; // buttons (KILL) are read this often
  const SEND_MS = 50; // sticks go out this often (the v2 frame period)
  const REPORT_MS = 1000; // instrument frames sent and drawn are reported this often
  const DOWN = -0.95; // a height stick at or below this is "fully down"
  const STORE = "quadgs.pad.";
  const DEFAULTS = {
    deadband: 0.08,
    expo: 0.3,
    max_deg: cfg.maxDeg,
    climb_mps: 0.3,
    roll: { axis: 2, invert: false },
    pitch: { axis: 3, invert: false },
    climb: { axis: 1, invert: true, mode: "rate" },
    arm_button: 0,
    kill_button: 1,
  };

  // -- the websocket (re-opened while the page lives) --------------------------------------
  let ws = null;
  let stopped = false;
  let inst = null;
  let drawPending = false;
  // The server slows this tab's 3D view while the instruments draw fewer frames than they
  // are sent (quadgs.groundstation.scene_rate): both counts, once a second.
  const frames = { sent: 0, drawn: 0, since: performance.now() };
  const report = () => {
    const now = performance.now();
    if (now - frames.since < REPORT_MS) return;
    if (ws && ws.readyState === 1 && frames.sent > 0) {
      const span_s = (now - frames.since) / 1000;
      send({ frames: { sent: frames.sent, drawn: frames.drawn, span_s } });
    }
    frames.sent = 0;
    frames.drawn = 0;
    frames.since = now;
  };
  const connect = () => {
    if (stopped) return;
    ws = new WebSocket(
      `ws://${location.hostname}:${cfg.port}${cfg.path}?token=${encodeURIComponent(cfg.token)}`
    );
    ws.onopen = () => {
      st.online = true;
    };
    ws.onclose = () => {
      st.online = false;
      setTimeout(connect, 1000);
    };
    ws.onmessage = (e) => {
      const msg = JSON.parse(e.data);
      if (msg.instruments) {
        inst = msg.instruments;
        frames.sent += 1;
        if (!drawPending) {
          drawPending = true;
          requestAnimationFrame(draw);
        }
      }
    };
  };
  const send = (msg) => {
    if (ws && ws.readyState === 1) ws.send(JSON.stringify(msg));
  };
  const kill = () => {
    // Both paths: our socket and viser's unthrottled hotkey (either alone stops the motors).
    window.__quadgsKill = Date.now();
    send({ kill: true });
    document.documentElement.dispatchEvent(new KeyboardEvent("keydown", cfg.killEvent));
  };

  window.__quadgsPilotKill = () => send({ kill: true });

  // -- shaping -----------------------------------------------------------------------------
  const clamp = (v, lo, hi) => Math.min(Math.max(v, lo), hi);
  const shape = (v, s) => {
    const d = clamp(s.deadband, 0, 0.9);
    const a = Math.abs(v);
    if (a <= d) return 0;
    const x = Math.sign(v) * Math.min((a - d) / (1 - d), 1);
    const e = clamp(s.expo, 0, 1);
    return (1 - e) * x + e * x * x * x;
  };
  const load = (id) => {
    let saved = {};
    try {
      saved = JSON.parse(localStorage.getItem(STORE + id) || "{}");
    } catch (e) {
      saved = {};
    }
    const s = JSON.parse(JSON.stringify(DEFAULTS));
    for (const k of Object.keys(s)) {
      if (saved[k] === undefined) continue;
      s[k] = typeof s[k] === "object" ? Object.assign(s[k], saved[k]) : saved[k];
    }
    s.max_deg = clamp(Number(s.max_deg) || 0, 0, cfg.maxDeg);
    s.climb_mps = clamp(Number(s.climb_mps) || 0, 0, cfg.maxClimb);
    return s;
  };

  // -- the panel ---------------------------------------------------------------------------
  root.innerHTML = `
    <div id="quadgs-pad-status" style="font:13px system-ui,sans-serif;margin:2px 0">
      No gamepad: press a button on one to connect it.</div>
    <div id="quadgs-pad-lost" style="font:600 13px system-ui,sans-serif;color:#b00020"></div>
    <canvas id="quadgs-instruments" width="300" height="170"
      style="width:100%;max-width:300px;display:block;margin:4px 0;border-radius:8px"></canvas>
    <div style="display:flex;gap:10px;align-items:center;margin:4px 0;touch-action:none">
      <div id="quadgs-climb" title="climb rate: drag up or down, springs back"
        style="position:relative;width:34px;height:120px;border-radius:8px;background:#e8ecf4;
        touch-action:none;cursor:ns-resize">
        <div class="knob" style="position:absolute;left:5px;top:48px;width:24px;height:24px;
          border-radius:12px;background:#3066be"></div></div>
      <div id="quadgs-stick" title="roll and pitch: drag, springs back"
        style="position:relative;width:120px;height:120px;border-radius:60px;background:#e8ecf4;
        touch-action:none;cursor:move">
        <div class="knob" style="position:absolute;left:48px;top:48px;width:24px;height:24px;
          border-radius:12px;background:#3066be"></div></div>
      <div id="quadgs-pad-sticks" style="font:12px ui-monospace,monospace;white-space:pre"></div>
    </div>
    <details id="quadgs-pad-settings" style="font:12px system-ui,sans-serif">
      <summary>Gamepad settings (saved per pad in this browser)</summary>
      <div id="quadgs-pad-fields" style="display:grid;grid-template-columns:auto auto auto;
        gap:2px 6px;align-items:center;margin-top:4px"></div></details>`;
  const $ = (id) => document.getElementById(id);

  const FIELDS = [
    ["deadband", "Deadband [0-0.9]", null],
    ["expo", "Expo [0-1]", null],
    ["max_deg", `Roll/pitch at full stick [deg, <= ${cfg.maxDeg.toFixed(0)}]`, null],
    ["climb_mps", `Climb at full stick [m/s, <= ${cfg.maxClimb}]`, null],
    ["roll", "Roll axis", "axis"],
    ["pitch", "Pitch axis (up = nose down)", "axis"],
    ["climb", "Height axis", "axis"],
    ["arm_button", "ARM button", null],
    ["kill_button", "KILL button", null],
  ];
  const fields = $("quadgs-pad-fields");
  for (const [key, label, kind] of FIELDS) {
    const name = document.createElement("label");
    name.textContent = label;
    const input = document.createElement("input");
    input.type = "number";
    input.id = `quadgs-pad-${key}`;
    input.step = kind ? "1" : "0.01";
    input.style.width = "60px";
    fields.append(name, input);
    const extra = document.createElement("span");
    if (kind) {
      extra.innerHTML =
        `<label><input type="checkbox" id="quadgs-pad-${key}-invert"> invert</label>` +
        (key === "climb"
          ? ` <select id="quadgs-pad-climb-mode"><option value="rate">rate (hold)</option>` +
            `<option value="absolute">absolute (lever)</option></select>`
          : "");
    }
    fields.append(extra);
  }

  // -- state -------------------------------------------------------------------------------
  const st = {
    padId: null,
    s: load(""),
    buttons: [],
    lastSend: 0,
    manual: null, // {roll, pitch, climb} in [-1, 1] while the on-screen stick is held
    keys: new Set(),
    online: false, // the pilot websocket is open
  };
  window.__quadgsPilotState = st;
  connect();

  const showSettings = () => {
    const s = st.s;
    for (const [key, , kind] of FIELDS) {
      $(`quadgs-pad-${key}`).value = kind ? s[key].axis : s[key];
      if (kind) $(`quadgs-pad-${key}-invert`).checked = !!s[key].invert;
    }
    $("quadgs-pad-climb-mode").value = s.climb.mode;
  };
  const readSettings = () => {
    const s = st.s;
    for (const [key, , kind] of FIELDS) {
      const v = Number($(`quadgs-pad-${key}`).value);
      if (!Number.isFinite(v)) continue;
      if (kind) {
        s[key].axis = Math.round(v);
        s[key].invert = $(`quadgs-pad-${key}-invert`).checked;
      } else {
        s[key] = v;
      }
    }
    s.climb.mode = $("quadgs-pad-climb-mode").value;
    if (st.padId) localStorage.setItem(STORE + st.padId, JSON.stringify(s));
    st.s = load(st.padId || "");
  };
  fields.addEventListener("change", readSettings);
  showSettings();

  // -- on-screen stick and climb strip (pointer and touch) --------------------------------
  const dragArea = (el, onMove) => {
    const knob = el.querySelector(".knob");
    const place = (x, y) => {
      knob.style.left = `${((x + 1) / 2) * (el.clientWidth - 24)}px`;
      knob.style.top = `${((y + 1) / 2) * (el.clientHeight - 24)}px`;
    };
    const at = (e) => {
      const r = el.getBoundingClientRect();
      const x = clamp(((e.clientX - r.left) / r.width) * 2 - 1, -1, 1);
      const y = clamp(((e.clientY - r.top) / r.height) * 2 - 1, -1, 1);
      place(x, y);
      onMove(x, y);
    };
    el.addEventListener("pointerdown", (e) => {
      el.setPointerCapture(e.pointerId);
      el.dataset.held = "1";
      at(e);
      e.preventDefault();
    });
    el.addEventListener("pointermove", (e) => {
      if (el.dataset.held) at(e);
    });
    const release = () => {
      if (!el.dataset.held) return;
      delete el.dataset.held;
      place(0, 0);
      onMove(null, null);
    };
    el.addEventListener("pointerup", release);
    el.addEventListener("pointercancel", release);
  };
  const setManual = (part) => {
    const was = st.manual;
    const m = Object.assign(was || { roll: 0, pitch: 0, climb: 0 }, part);
    const idle = m.roll === 0 && m.pitch === 0 && m.climb === 0;
    const held = $("quadgs-stick").dataset.held || $("quadgs-climb").dataset.held;
    st.manual = idle && !held ? null : m;
    // Released: one centred message, only if this script was flying (the sliders may be).
    if (was && !st.manual) sendSticks(0, 0, 0, null, false);
  };
  dragArea($("quadgs-stick"), (x, y) =>
    setManual(x === null ? { roll: 0, pitch: 0 } : { roll: x, pitch: y })
  );
  dragArea($("quadgs-climb"), (x, y) => setManual({ climb: y === null ? 0 : -y }));

  // -- held keys: arrows roll/pitch, W/S climb; K is KILL on key-down ------------------------
  const KEYS = {
    ArrowLeft: ["roll", -1],
    ArrowRight: ["roll", 1],
    ArrowUp: ["pitch", -1],
    ArrowDown: ["pitch", 1],
    KeyW: ["climb", 1],
    KeyS: ["climb", -1],
  };
  // Keys fly only when nothing has focus: a focused slider or box keeps its own arrow keys.
  const typing = (e) => {
    const t = e.target;
    return !!t && t !== document.body && t !== document.documentElement && t.tagName !== "CANVAS";
  };
  const keyInput = () => {
    const m = { roll: 0, pitch: 0, climb: 0 };
    for (const code of st.keys) m[KEYS[code][0]] += KEYS[code][1];
    return m;
  };
  const onKeyDown = (e) => {
    if (typing(e) || !e.isTrusted) return;
    if (e.code === "KeyK") {
      // viser hears this key-down too (its hotkey); ours goes by the socket as well.
      window.__quadgsKill = Date.now();
      send({ kill: true });
      return;
    }
    if (!KEYS[e.code]) return;
    e.stopImmediatePropagation(); // the camera must not move while the keys fly
    e.preventDefault();
    st.keys.add(e.code);
    setManual(keyInput());
  };
  const onKeyUp = (e) => {
    if (!st.keys.has(e.code)) return; // not a key this script took on key-down
    e.stopImmediatePropagation();
    st.keys.delete(e.code);
    setManual(keyInput());
  };
  const onBlur = () => {
    if (!st.keys.size) return;
    st.keys.clear();
    setManual({ roll: 0, pitch: 0, climb: 0 });
  };
  window.addEventListener("keydown", onKeyDown, true);
  window.addEventListener("keyup", onKeyUp, true);
  window.addEventListener("blur", onBlur);

  // -- sending -----------------------------------------------------------------------------
  function sendSticks(roll, pitch, climb, height, down) {
    const s = st.s;
    const sticks = {
      roll_deg: roll * s.max_deg,
      pitch_deg: pitch * s.max_deg,
      climb_mps: climb * s.climb_mps,
      down: down,
    };
    if (height !== null) sticks.height_m = height;
    send({ sticks });
    st.lastSend = Date.now();
    $("quadgs-pad-sticks").textContent =
      `roll  ${sticks.roll_deg.toFixed(1).padStart(5)} deg\n` +
      `pitch ${sticks.pitch_deg.toFixed(1).padStart(5)} deg\n` +
      (height !== null
        ? `height ${height.toFixed(2)} m`
        : `climb ${sticks.climb_mps.toFixed(2).padStart(5)} m/s`);
  }

  const pads = () =>
    navigator.getGamepads ? Array.from(navigator.getGamepads()).filter((p) => p && p.connected) : [];

  const tick = () => {
    report();
    const pad = pads()[0];
    if (!pad) {
      if (st.padId) {
        // Like a closed tab: the station centres the sticks and stops streaming.
        send({ lost: `gamepad ${st.padId} disconnected` });
        $("quadgs-pad-lost").textContent =
          `Gamepad "${st.padId}" disconnected: roll and pitch centred, ` +
          "the vehicle's failsafe takes over.";
        $("quadgs-pad-status").textContent = "No gamepad: press a button on one to connect it.";
        st.padId = null;
        $("quadgs-pad-sticks").textContent = "";
        st.s = load("");
        showSettings();
      }
      if (st.manual && Date.now() - st.lastSend >= SEND_MS) {
        sendSticks(clamp(st.manual.roll, -1, 1), clamp(st.manual.pitch, -1, 1),
          clamp(st.manual.climb, -1, 1), null, false);
      }
      return;
    }
    if (pad.id !== st.padId) {
      st.padId = pad.id;
      st.s = load(pad.id);
      st.buttons = pad.buttons.map((b) => b.pressed);
      showSettings();
      $("quadgs-pad-lost").textContent = "";
      $("quadgs-pad-status").textContent =
        `Gamepad: ${pad.id} (${pad.mapping === "standard" ? "standard mapping" : "remap it below"})`;
    }
    const s = st.s;
    const axis = (m) => {
      const v = Number(pad.axes[m.axis]) || 0;
      return clamp(m.invert ? -v : v, -1, 1);
    };
    const h = axis(s.climb);
    const down = h <= DOWN;
    const pressed = pad.buttons.map((b) => b.pressed);
    const rising = (i) => pressed[i] && !st.buttons[i];
    if (rising(s.kill_button)) kill();
    if (rising(s.arm_button)) send({ arm: true, down });
    st.buttons = pressed;
    if (Date.now() - st.lastSend < SEND_MS) return;
    const m = st.manual;
    sendSticks(
      m ? m.roll : shape(axis(s.roll), s),
      m ? m.pitch : shape(axis(s.pitch), s),
      m ? m.climb : s.climb.mode === "rate" ? shape(h, s) : 0,
      !m && s.climb.mode === "absolute" ? (h + 1) / 2 : null,
      down
    );
  };
  // -- instruments: artificial horizon, heading tape (top), altitude tape (right) -----------
  window.__quadgsInstFrames = 0;
  function draw() {
    drawPending = false;
    const c = $("quadgs-instruments");
    if (!c || !inst) return;
    const g = c.getContext("2d");
    const W = c.width;
    const H = c.height;
    const tapeW = 62;
    const headH = 26;
    const hw = W - tapeW;
    const hh = H - headH;
    const cx = hw / 2;
    const cy = headH + hh / 2;
    const pxPerDeg = hh / 40; // the horizon shows +-20 deg of pitch
    const roll = inst.roll_deg ?? 0;
    const pitch = inst.pitch_deg ?? 0;
    g.save();
    g.beginPath();
    g.rect(0, headH, hw, hh);
    g.clip();
    g.translate(cx, cy);
    g.rotate((-roll * Math.PI) / 180);
    g.translate(0, pitch * pxPerDeg);
    g.fillStyle = "#3b82c4";
    g.fillRect(-W, -2 * H, 2 * W, 2 * H);
    g.fillStyle = "#8a5a2b";
    g.fillRect(-W, 0, 2 * W, 2 * H);
    g.strokeStyle = "#fff";
    g.fillStyle = "#fff";
    g.font = "10px system-ui,sans-serif";
    g.lineWidth = 1;
    for (let d = -30; d <= 30; d += 5) {
      const y = -d * pxPerDeg;
      const half = d === 0 ? W : d % 10 === 0 ? 28 : 14;
      g.beginPath();
      g.moveTo(-half, y);
      g.lineTo(half, y);
      g.stroke();
      if (d !== 0 && d % 10 === 0) g.fillText(String(d), 32, y + 3);
    }
    g.restore();
    // The aircraft symbol stays fixed.
    g.strokeStyle = "#ffd400";
    g.lineWidth = 3;
    g.beginPath();
    g.moveTo(cx - 40, cy);
    g.lineTo(cx - 12, cy);
    g.lineTo(cx, cy + 8);
    g.lineTo(cx + 12, cy);
    g.lineTo(cx + 40, cy);
    g.stroke();
    g.fillStyle = "#fff";
    g.font = "11px ui-monospace,monospace";
    g.fillText(`R ${roll.toFixed(1)}  P ${pitch.toFixed(1)}`, 6, H - 6);
    // Heading tape.
    g.fillStyle = "#222";
    g.fillRect(0, 0, hw, headH);
    const hdg = inst.heading_deg;
    g.fillStyle = "#fff";
    g.strokeStyle = "#fff";
    g.lineWidth = 1;
    if (hdg !== null && hdg !== undefined) {
      const pxPerHdg = hw / 90;
      for (let d = Math.floor((hdg - 50) / 10) * 10; d <= hdg + 50; d += 10) {
        const x = cx + (d - hdg) * pxPerHdg;
        const n = ((d % 360) + 360) % 360;
        g.beginPath();
        g.moveTo(x, headH - (n % 30 === 0 ? 9 : 5));
        g.lineTo(x, headH);
        g.stroke();
        if (n % 30 === 0) {
          const name = { 0: "N", 90: "E", 180: "S", 270: "W" }[n] ?? String(n / 10);
          g.fillText(name, x - 4, 11);
        }
      }
      g.fillStyle = "#ffd400";
      g.fillText(`${hdg.toFixed(0).padStart(3, "0")}`, cx - 10, headH - 1);
    }
    // Altitude tape: 0 to 1.2 m; estimate (white), setpoint (green), truth (orange).
    const x0 = hw;
    g.fillStyle = "#222";
    g.fillRect(x0, 0, tapeW, H);
    const top = 8;
    const bottom = H - 10;
    const yOf = (m) => bottom - (clamp(m, 0, 1.2) / 1.2) * (bottom - top);
    g.strokeStyle = "#888";
    g.fillStyle = "#bbb";
    g.font = "10px ui-monospace,monospace";
    for (let m = 0; m <= 1.2001; m += 0.2) {
      const y = yOf(m);
      g.beginPath();
      g.moveTo(x0, y);
      g.lineTo(x0 + 8, y);
      g.stroke();
      g.fillText(m.toFixed(1), x0 + 10, y + 3);
    }
    const mark = (m, colour, dx, label) => {
      if (m === null || m === undefined) return;
      const y = yOf(m);
      g.fillStyle = colour;
      g.beginPath();
      g.moveTo(x0 + 30 + dx, y);
      g.lineTo(x0 + 40 + dx, y - 5);
      g.lineTo(x0 + 40 + dx, y + 5);
      g.closePath();
      g.fill();
      if (label) g.fillText(label, x0 + 30, Math.max(y - 7, 8));
    };
    mark(inst.height_ref_m, "#35c759", 0, null);
    mark(inst.true_height_m, "#ff9f0a", 10, null);
    mark(inst.height_m, "#fff", 20, inst.height_m === null ? null : inst.height_m.toFixed(2));
    window.__quadgsInstFrames += 1;
    frames.drawn += 1;
  }

  const timer = setInterval(tick, POLL_MS);
  window.__quadgsPilotStop = () => {
    stopped = true;
    clearInterval(timer);
    window.removeEventListener("keydown", onKeyDown, true);
    window.removeEventListener("keyup", onKeyUp, true);
    window.removeEventListener("blur", onBlur);
    if (ws) {
      ws.onclose = null;
      ws.close();
    }
  };
})();

/*
 * qg_core.h -- the flight program of the quadrotor (thesis appendix A.4) as plain C99.
 *
 * One core, two firmwares (shared/spec/MODEL.md, "Firmware"):
 *   QG_KIND_THESIS  the A.4 listing exactly, defects included (missing `break` after case 1,
 *                   psi covariance bug, W divided by 0.02 s, Wx starting at 1, integer
 *                   offsets, one uplink packet per tick, motors running from boot, basic
 *                   telemetry only);
 *   QG_KIND_V2      the defects fixed plus the protocol extensions of PROTOCOL.md (boots
 *                   disarmed, ARM with the stick down, KILL latched, heartbeat failsafe,
 *                   telemetry profiles with `#fields` and `*HH` checksums, divider) and the
 *                   ground idle (armed with the stick down: 1150 us, still roll/pitch filters).
 *
 * The core does no I/O: no Arduino headers, no globals, no allocation, float only (on AVR
 * `double` is a 32-bit float, so the listing computes in float; this core writes every
 * literal with an `f` suffix so that a host build computes the very same float32 values).
 * Build it with -ffp-contract=off (no fused multiply-add) and without -ffast-math: the
 * simulator's Python twin (simulator/firmware.py) performs the same float32 operations in
 * the same order, and tests/test_firmware_core.py requires them to agree tick by tick.
 *
 * Typical use (the Arduino sketch, or a host harness):
 *
 *     qg_state s;
 *     qg_init(&s, QG_KIND_V2);               // nominal parameters, see qg_default_params
 *     for (i = 0; i < s.params.offset_readings; i++)
 *         qg_calibrate_add(&s, adc, mag);     // readings at rest, motors off
 *     qg_calibrate_finish(&s);
 *     every 20 ms:
 *         qg_receive(&s, bytes, n);           // what arrived on UART0 since the last tick
 *         flags = qg_tick(&s, millis(), adc, mag, servo_us, telemetry);
 *         write servo_us[0..3] to the ESCs (0 = no pulse / stopped)
 *         n = qg_format_line(flags, telemetry, buf, sizeof buf); send buf[0..n)
 *
 * Boot (what the caller does around the core; simulator.firmware.boot_timeline describes
 * the same with times):
 *   thesis: print "Calculating offset. Please wait " (println), 5000 calibration readings
 *           about 11 ms apart (each waits 10 ms for the compass), then write 0 us, 5 s later
 *           1000 us, 5 s later 1200 us on the ESCs (the listing attaches only servo1; the
 *           twin and this core's users drive all four), then the 20 ms loop starts at once.
 *   v2:     servos at 0 us from power-up, print the same status line, 500 calibration
 *           readings about 1 ms apart (no compass wait; the compass word is not needed for
 *           the offsets), then the loop.
 *
 * Sensor input of a tick (as analogRead and the HMC6352 return them):
 *   adc[7] = { ax, ay, az, gx, gy, gz, range }  counts 0..1023 (pins 10, 11, 12, 15, 14, 13, 8)
 *   mag_tenths                                  heading word, tenths of degree, 0..3599
 *
 * v2 protocol details (the same in simulator/firmware.py):
 *   - every complete packet in the ring is handled each tick; a byte that is not 255 where a
 *     packet should start, a 255 followed by 255, or 255,VAR,255 is dropped (stray_bytes),
 *     exactly as protocol.uplink.UplinkDecoder resynchronises;
 *   - a valid packet (it feeds the heartbeat) is one with a known VAR 1..7, whatever its
 *     value; a refused value counts in bad_value; an unknown VAR counts in unknown_var;
 *   - ARM: refused (arm_refused) while h_ref > 0.05 m or the failsafe is latched; while
 *     already armed it changes nothing (clearing the landing flags in flight would disable
 *     the landing cut); accepted, it sets StopEngine = 1 and clears the landing and KILL flags;
 *   - KILL: StopEngine = 0 in this very tick, clears the failsafe latch;
 *   - on the ground: armed, h_ref <= 0.05 m and the height below 0.15 m (decided after the
 *     uplink and the failsafe) -> every servo gets ground_idle_us (1150 us) instead of the
 *     LQR's command, and the next tick's roll and pitch filters hold still (no gyro
 *     prediction, no process noise); raising h_ref above 0.05 m lifts off at once;
 *   - failsafe: armed and (t_ms - last valid packet) >= 1000 ms -> phi_ref = theta_ref = 0,
 *     the landing cut armed, h_ref lowered by 0.004 m per tick down to 0; while latched the
 *     setpoint packets are ignored; the landing cut then stops the motors below 0.15 m;
 *   - telemetry: a line on every divider-th tick; the `#fields` line goes with the first full
 *     line after the profile is selected, and then whenever 5000 ms have passed since the
 *     last one.
 *
 * Telemetry values of a tick, QG_FULL_FIELD_COUNT floats in PROTOCOL.md's full-profile order:
 *   t_ms, armed, phi, theta, psi, z, w, p, q, r, ax, ay, az, heading, pwm1, pwm2, pwm3, pwm4,
 *   phi_ref, theta_ref, z_ref
 * (the thesis build fills them too, but only ever sends the basic line `z,w`).
 *
 * Agreement with the twin: on the host (glibc sinf/cosf/expf, which numba also calls) the
 * core and simulator/firmware.py agree bit for bit (tests/test_firmware_core.py). On the AVR,
 * avr-libc's sin/cos/exp are not glibc's and nothing guarantees the same last bits (nor
 * subnormals); tests/test_avr_twin.py compares the emulated board's lines with the twin's
 * (identical so far).
 *
 * The core takes the compass word it is given: the v2 sketch passes the one it collected at
 * this tick, the answer to the request of the previous tick (firmware/CORE_REQUESTS.md).
 */
#ifndef QG_CORE_H
#define QG_CORE_H

#include <stdint.h>

#include "qg_fields.h" /* generated from quadgs.protocol.downlink.FULL_FIELDS */
#include "qg_params.h" /* qg_params, generated from quadgs.simulator.firmware_layout */
#include "qg_state.h"  /* qg_state and QG_RX_SIZE, generated from the same layout */

#ifdef __cplusplus
extern "C" {
#endif

#define QG_KIND_THESIS 0
#define QG_KIND_V2 1

#define QG_ADC_CHANNELS 7
#define QG_OFFSET_CHANNELS 6

/* qg_tick's return value: which downlink lines this tick sends. */
#define QG_FLAG_BASIC 1  /* a basic line `height,W` */
#define QG_FLAG_FULL 2   /* a full-profile data line with checksum */
#define QG_FLAG_HEADER 4 /* a `#fields,...` line precedes the full line */

/* Uplink variables (PROTOCOL.md). */
#define QG_VAR_ROLL 1
#define QG_VAR_PITCH 2
#define QG_VAR_HEIGHT 3
#define QG_VAR_MOTORS 4
#define QG_VAR_HEARTBEAT 5
#define QG_VAR_PROFILE 6
#define QG_VAR_DIVIDER 7
#define QG_START_BYTE 255
#define QG_MOTORS_KILL 0
#define QG_MOTORS_ARM 1
#define QG_PROFILE_BASIC 0
#define QG_PROFILE_FULL 1
#define QG_DIVIDER_MAX 50

/* Longest line qg_format_line can produce, header and data line together, with margin. */
#define QG_LINE_MAX 512

/* sizeof(qg_state), for hosts that mirror the struct (ctypes). */
unsigned long qg_state_bytes(void);

/* Fill p with the nominal parameters of `kind` (the listing's literals, as floats). */
void qg_default_params(qg_params *p, int kind);

/* Reset s to power-up for `kind` with the nominal parameters (qg_default_params). A host may
 * overwrite s->params afterwards (parameter variants) before calibrating. Returns 0, or -1
 * for an unknown kind (s is then set up as v2). */
int qg_init(qg_state *s, int kind);

/* One offset-calibration reading at rest (motors off). thesis: offset = int(adc*0.9 +
 * offset*0.1) per channel, in effect the last reading truncated; v2: summed for the mean.
 * mag_tenths is read by the thesis (the listing's offsets 6 and 7 are never used) and
 * ignored by v2. */
void qg_calibrate_add(qg_state *s, const int16_t adc[QG_ADC_CHANNELS], int16_t mag_tenths);

/* End the calibration. v2: offset = (float)sum / (float)count (exact sums); no-op for thesis. */
void qg_calibrate_finish(qg_state *s);

/* Append n received bytes to the ring; returns how many were accepted (the rest dropped,
 * counted in rx_overflow). */
int qg_receive(qg_state *s, const uint8_t *data, int n);

/* One 20 ms control tick at millis() = t_ms: convert the readings, height filter, landing
 * cut, EKF, uplink handling (thesis: at most one packet; v2: every complete packet), v2
 * failsafe, LQR. Writes the four servo widths (int16 writeMicroseconds values: the float
 * command (base - K.e) * StopEngine truncated toward zero; 0 = stopped) and the 21 telemetry
 * values; returns QG_FLAG_* bits saying which lines this tick sends. */
int qg_tick(qg_state *s, uint32_t t_ms, const int16_t adc[QG_ADC_CHANNELS], int16_t mag_tenths,
            int16_t servo_us[4], float telemetry[QG_FULL_FIELD_COUNT]);

/* The bytes of the lines a tick sends (flags from qg_tick), exactly as
 * protocol.downlink.format_fields_header / format_full / format_basic produce them, each
 * ending in "\r\n". Writes at most `size` bytes (no terminating NUL is counted); returns the
 * number of bytes, or -1 if `size` is too small. */
int qg_format_line(int flags, const float telemetry[QG_FULL_FIELD_COUNT], char *out, int size);

/* The pieces of qg_format_line, same conventions. */
int qg_format_basic(float height_m, float w_mps, char *out, int size);
int qg_format_full(const float telemetry[QG_FULL_FIELD_COUNT], char *out, int size);
int qg_format_fields_header(char *out, int size);

/* Arduino's Print::printFloat(value, digits) (arduino-core-avr Print.cpp), in float
 * arithmetic: "nan", "inf", "ovf" beyond +-4294967040, '-' then value + 0.5/10^digits split
 * into the unsigned long integer part and digits taken one at a time by *10 and truncation.
 * Every number of every line goes through it. */
int qg_format_float(float value, int digits, char *out, int size);

#ifdef __cplusplus
}
#endif

#endif /* QG_CORE_H */

"""``analyze()``: a recording against the nominal model, findings, verdict and report.

One path for every log: the nominal model (the thesis twin for a quadrec recording, the
vehicle identified from the data for a log of another flight stack) gives the residual bases;
:mod:`~quadgs.analyzer.locate` cuts them into mismatch windows, :mod:`~quadgs.analyzer.select`
accepts the candidates the model supports, :mod:`~quadgs.analyzer.report` draws them.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from threadpoolctl import threadpool_limits

from quadgs.analyzer.effects import Candidate
from quadgs.analyzer.errors import AnalysisError
from quadgs.analyzer.experiments import Experiment
from quadgs.analyzer.fit import LinearFit, Stack, heldout_rms, project
from quadgs.analyzer.flight import Flight, load_flight
from quadgs.analyzer.locate import (
    MATERIAL,
    VARIABLE_UNITS,
    WINDOW_MEANING,
    WINDOW_UNITS,
    Windows,
    cross_correlation,
    dependence,
    ljung_box,
    mismatch_windows,
    window_values,
)
from quadgs.analyzer.model import Basis
from quadgs.analyzer.nominal import IDENTIFIED, THESIS_TWIN, ThesisTwin, nominal_kind
from quadgs.analyzer.registry import BY_ID, THESIS_BY_ID, not_observable, tie_between
from quadgs.analyzer.result import AnalysisResult, Finding
from quadgs.analyzer.select import (
    Selection,
    Term,
    combined,
    final_fit,
    forward_select,
    nuisance_mask,
    try_on_residual,
)
from quadgs.simulator.params import NOMINAL, VehicleParams

if TYPE_CHECKING:
    from quadgs.analyzer.foreign import ImportedLog
    from quadgs.analyzer.identified import IdentifiedVehicle
    from quadgs.analyzer.identified_basis import IdentifiedBasis

#: Channels whose window residuals are located, explained and plotted.
MAIN_CHANNELS = ("z", "p", "q", "r", "az", "heading")
#: Catch-all: p-value (after a Bonferroni factor) below which residual structure that the
#: accepted model leaves is reported as unexplained.
UNEXPLAINED_P = 1e-7
#: Times the known effects are tried on flagged residual structure before it is reported.
RESIDUAL_ROUNDS = 2


def _imported(
    path: str | os.PathLike[str],
    reference: str | os.PathLike[str] | None,
    report_dir: str | os.PathLike[str] | None,
) -> tuple[IdentifiedVehicle, IdentifiedBasis, ImportedLog] | AnalysisResult:
    """Import a log of another flight stack and identify its vehicle: the nominal model and
    the flight's residual bases, or, when no vehicle can be identified, the import alone."""
    from quadgs.analyzer.foreign import locate_import, unidentified
    from quadgs.analyzer.identified_basis import IdentifiedBasis
    from quadgs.importers.detect import import_log

    table = import_log(path)
    ref_table = import_log(reference) if reference is not None else None
    log = locate_import(table)
    try:
        basis = IdentifiedBasis(table, ref_table, log.phases)
    except AnalysisError as exc:
        return unidentified(path, log, str(exc), report_dir)
    return basis.vehicle, basis, log


def _one_blas_thread(analysis: Callable[..., AnalysisResult]) -> Callable[..., AnalysisResult]:
    """Run ``analysis`` with the BLAS libraries on one thread.

    The stacked system is tall and narrow (up to about 100 000 rows by tens of columns): a
    second BLAS thread gains little on such products, and where the cores are shared (the
    evaluation's two workers, the dashboard beside an analysis) its thread handshakes cost
    more than the work (measured here under load: 28 ms of CPU per fit on two threads, 6 ms
    on one). The threads only split the output, so the results are the same.
    """

    @functools.wraps(analysis)
    def run(*args: object, **kwargs: object) -> AnalysisResult:
        with threadpool_limits(limits=1, user_api="blas"):
            return analysis(*args, **kwargs)

    return run


@_one_blas_thread
def analyze(
    recording_or_path: object,
    report_dir: str | os.PathLike[str] | None = None,
    progress: Callable[[str, int, int], object] | None = None,
    params: VehicleParams = NOMINAL,
    closed_loop: bool = True,
    candidates: list[Candidate] | None = None,
    reference: str | os.PathLike[str] | None = None,
    set_down_heading_deg: float | None = None,
    trace: Callable[[str], object] | None = None,
) -> AnalysisResult:
    """Compare a recording with the nominal model and explain the differences.

    Parameters
    ----------
    recording_or_path : str, path or protocol.recording.Recording
        The recording (full telemetry profile), or a log of another flight stack (PX4 ULog,
        ArduPilot DataFlash, bracket-prefixed tables; chosen by content). Either goes through
        the same stages against its nominal model (:mod:`analyzer.nominal`): the thesis
        twin, or the vehicle identified from the log (:mod:`analyzer.identified_basis`).
    report_dir : str or path, optional
        Where to write the PNG plots.
    progress : callable, optional
        ``progress(stage, done, total)`` as the work advances (the CLI draws a tqdm bar).
    params : VehicleParams
        The nominal vehicle.
    closed_loop : bool
        Fly the recorded setpoints in the simulator, nominal and corrected (for the report
        and ``closed_loop`` in the result).
    candidates : list of Candidate, optional
        The effect library (default: the nominal model's, :func:`analyzer.registry.library`
        for the thesis twin).
    reference : str or path, optional
        For a log of another flight stack: a flight of the same vehicle to identify the
        nominal model from (and to test a mass change against).
    set_down_heading_deg : float, optional
        The heading [deg from north] the vehicle was set down at, when the pilot knows it
        (a tie experiment asks for one): the compass at rest is read against it instead of
        against north.
    trace : callable, optional
        Called with each line of the search's trace (``quadgs analyze --trace``): per round
        the candidates tested with their gain, robust Wald, held-out gain and verdict, and
        what entered, left or was swapped and why.

    Returns
    -------
    AnalysisResult

    Raises
    ------
    AnalysisError, protocol.errors.RecordingError, importers.errors.LogImportError
        For a recording or log that cannot be analysed (the message names the file and line).
    """
    context: list[str] = []
    notes: list[str] = []
    imported: ImportedLog | None = None
    if isinstance(recording_or_path, str | os.PathLike) and nominal_kind(recording_or_path) == (
        IDENTIFIED
    ):
        found = _imported(recording_or_path, reference, report_dir)
        if isinstance(found, AnalysisResult):
            return found
        nominal, basis, imported = found
        flight = basis.flight
        context, notes = imported.lines(), basis.notes()
    else:
        if reference is not None:
            raise AnalysisError(
                f"{reference}: a reference flight is for logs of other vehicles; the thesis "
                "vehicle's nominal model is its twin"
            )
        flight = load_flight(recording_or_path, params)
        if set_down_heading_deg is not None:
            flight = replace(flight, set_down_heading_deg=float(set_down_heading_deg))
        nominal = ThesisTwin(params)
        basis = nominal.basis(flight)
        notes = [f"{k} is not tested: {v}" for k, v in not_observable().items()]
    twin = nominal.kind == THESIS_TWIN
    cands = nominal.candidates(basis) if candidates is None else candidates
    total = len(cands) * 3 + 4

    done = 0

    def step(stage: str, n: int = 1) -> None:
        nonlocal done
        done += n
        if progress:
            progress(stage, min(done, total), total)

    main = nominal.main_channels
    stack = Stack(basis.channels)
    variables = nominal.variables(basis)
    step("nominal model")
    before = _windows(basis, {}, main)
    if twin:
        diagnostics = _diagnostics(basis, stack, before, variables)
    else:
        assert imported is not None
        diagnostics = {"import": imported.to_json(), "identified": basis.diagnostics()}
    mismatches = []
    for name in main:
        if name in before:
            mismatches += mismatch_windows(flight, before[name])
    mismatches.sort(key=lambda m: (float(m["t_start"]), str(m["channel"])))
    step("located")

    selection = forward_select(stack, basis, cands, lambda n: step("candidates", n), trace)
    fit = final_fit(stack, selection.terms)
    refiltered = _refiltered(basis, stack, selection.terms, fit.beta)
    if refiltered is not None:
        # The noise model was read off a residual the accepted effects dominate: the search
        # runs again with the one their fit leaves.
        if trace:
            trace("the rate channels' noise model is re-read from that residual; search again")
        stack = refiltered
        for key in [k for k in basis.cache if isinstance(k, tuple) and k[:1] == ("term",)]:
            del basis.cache[key]
        selection = forward_select(stack, basis, cands, lambda n: step("candidates", n), trace)
        fit = final_fit(stack, selection.terms)
    done = len(cands) * 3 + 2
    after_raw = _fitted_raw(basis, selection.terms, fit.beta)
    after = _windows(basis, after_raw, main)
    unexplained = _unexplained(flight, after, variables)
    tried: dict[str, str] = {}
    for _ in range(RESIDUAL_ROUNDS):
        if not unexplained:
            break
        # The known effects first: structure is unexplained only if none of them explains it.
        flagged = {str(u["channel"]) for u in unexplained}
        added, tried = try_on_residual(stack, basis, cands, selection, flagged, trace)
        if added is None:
            break
        fit = final_fit(stack, selection.terms)
        after_raw = _fitted_raw(basis, selection.terms, fit.beta)
        after = _windows(basis, after_raw, main)
        unexplained = _unexplained(flight, after, variables)
    for u in unexplained:
        if tried:
            listed = "; ".join(f"{k}: {v}" for k, v in tried.items())
            u["tried"] = tried
            u["description"] = str(u["description"]) + f" Tried on it: {listed}."
    findings = _findings(basis, stack, selection, fit, before, after, twin)
    # What this flight cannot measure, said as ties (the thesis twin's effects).
    unmeasured = _unmeasured_ties(basis, findings) if twin else []
    step("explained")
    result = AnalysisResult(
        recording=flight.name,
        mismatches=mismatches,
        findings=findings,
        unexplained=unexplained,
        diagnostics=diagnostics,
        candidates=_candidate_table(selection),
        duration_s=flight.duration_s,
        airborne_s=flight.airborne_s,
        notes=notes,
        context=context,
        nominal=nominal,
        ties=[entry for entry, _, _ in unmeasured],
        read_warnings=[
            *flight.warnings,
            *(
                f"candidate {k} could not be evaluated on this recording ({v})"
                for k, v in selection.failed.items()
            ),
        ],
    )
    if imported is not None:
        # One airborne time: the located flight's, which its Flight line states; the
        # analysed samples are a part of it, said as such.
        lo, hi = imported.table.span_s
        result.duration_s, result.airborne_s = hi - lo, imported.phases.airborne_s
        result.analysed_s, result.analysed_words = basis.analysed_s, basis.analysed_words()
    sims = None
    if closed_loop and twin:
        from quadgs.analyzer.replay import closed_loop_replay

        sims = closed_loop_replay(flight, [s for f in findings for s in f.sim_effects])
        result.closed_loop = sims.summary() if sims is not None else {}
    step("closed-loop replay")
    if report_dir is not None:
        from quadgs.analyzer.evidence import finding_evidence
        from quadgs.analyzer.report import write_report

        evidence = finding_evidence(stack, selection.terms, [f.channel for f in findings])
        experiment_files = _write_experiments(Path(report_dir), findings, unmeasured)
        if imported is not None:
            experiment_files.append(Path(imported.plot(report_dir)).name)
            experiment_files += basis.plots(report_dir)
        result.report_files = experiment_files + write_report(
            Path(report_dir),
            flight,
            basis,
            result,
            before,
            after,
            variables,
            sims,
            after_raw,
            evidence=evidence,
        )
    step("report")
    return result


#: A channel's noise model is re-read from the accepted model's residual when its noise
#: scale drops under this fraction of the nominal residual's, or an AR coefficient moves by
#: more than :data:`REFILTER_AR`.
REFILTER_SIGMA = 0.8
REFILTER_AR = 0.2
#: The channels whose noise model is re-read: the gyros, where a moment the controller answers
#: dominates the nominal residual. The accelerometers' noise is their vibration, which no
#: effect's column changes much; re-read there, the noise model left by an accepted
#: specific-force accelerometer let a drag with a fitted lag gain more than it (a 40 s
#: flight beside blade flapping, tests/test_analyzer_multi_sensors.py).
REFILTER_CHANNELS = ("p", "q", "r")


def _refiltered(basis: Basis, stack: Stack, terms: list[Term], beta: np.ndarray) -> Stack | None:
    """A stack whose noise scales and whitening come from the accepted model's residual,
    or None when they hardly differ from the nominal residual's.

    Each channel's AR(2) filter and noise scale are estimated from the nominal residual.
    Where one effect dominates it (a blade-flapping moment in the rates is tens of times
    the noise), they describe that effect, not the noise: the rate channels' filter becomes
    nearly a first difference and the scale grows by half, which takes a gyro scale's or an
    inertia's chi-square from hundreds to a few. Estimated again from what the accepted
    effects leave (feasible generalised least squares), the noise model is the noise's.
    """
    if not terms:
        return None
    fitted = _fitted_raw(basis, terms, beta)
    residuals = {
        name: basis.channels[name].y - fitted[name]
        for name in REFILTER_CHANNELS
        if name in fitted and name in stack.preps
    }
    if not residuals:
        return None
    new = Stack(basis.channels, residuals)
    for name in residuals:
        old, now = stack.preps[name], new.preps[name]
        if now.sigma < REFILTER_SIGMA * old.sigma or np.max(np.abs(now.ar - old.ar)) > REFILTER_AR:
            return new
    return None


def _fitted_raw(basis: Basis, terms: list[Term], beta: np.ndarray) -> dict[str, np.ndarray]:
    """The accepted model's contribution per channel in channel units (raw columns)."""
    out: dict[str, np.ndarray] = {}
    k = 0
    for term in terms:
        for col in term.design.linear:
            for name, v in col.items():
                out[name] = out.get(name, 0.0) + beta[k] * v
            k += 1
        if term.design.offset:
            for name, v in term.design.offset.items():
                out[name] = out.get(name, 0.0) + v
    return out


def _windows(
    basis: Basis, fitted: dict[str, np.ndarray], main: tuple[str, ...] = MAIN_CHANNELS
) -> dict[str, Windows]:
    out = {}
    for name in main:
        ch = basis.channels.get(name)
        if ch is None or ch.n < 50:
            continue
        resid = ch.y - fitted.get(name, 0.0)
        out[name] = window_values(ch, resid)
    return out


def _diagnostics(
    basis: Basis, stack: Stack, windows: dict[str, Windows], variables: dict[str, np.ndarray]
) -> dict[str, object]:
    out: dict[str, object] = {}
    pwm = basis.flight.pwm_us
    for name in MAIN_CHANNELS:
        if name not in stack.preps or name not in windows:
            continue
        prep = stack.preps[name]
        e = stack.y[stack.offsets[name]]
        ch = prep.channel
        xc = {}
        for m in range(4):
            u = project(ch, pwm[ch.rows, m])
            c, lag, bound = cross_correlation(e, u)
            xc[f"pwm{m + 1}"] = {"max": c, "lag": lag, "bound_99": bound}
        dep = dependence(windows[name], variables)
        leading = max(dep, key=lambda v: dep[v]["chi2"]) if dep else None
        out[name] = {
            "noise_rms": prep.sigma / float(np.median(ch.w)),
            "whiteness_p": ljung_box(e),
            "xcorr_pwm": xc,
            "dependence": dep,
            "leading_variable": leading,
        }
    return out


def _where(flight: Flight, win: Windows | None) -> str:
    if win is None or not len(win.value):
        return "over the whole flight"
    z = np.abs(win.value) / np.maximum(win.se, 1e-12)
    top = np.argsort(-z)[: max(3, len(z) // 5)]
    mask = np.zeros(flight.n, bool)
    for k in top:
        mask[win.rows[k]] = True
    t = flight.t_s[mask]
    return f"most visible in {flight.regime_name(mask)} ({t.min():.0f}-{t.max():.0f} s)"


def _first_sentence(doc: str) -> str:
    text = " ".join(doc.replace("``", "").split())
    return text.split(". ")[0].rstrip(".") + "."


def _fmt_params(params: dict[str, float], unc: dict[str, float]) -> str:
    parts = []
    for k, v in params.items():
        if k.startswith("_") or k == "motor":
            continue
        s = unc.get(k, float("nan"))
        parts.append(f"{k} = {v:.4g} +- {s:.2g}" if np.isfinite(s) else f"{k} = {v:.4g}")
    return ", ".join(parts)


def _findings(
    basis: Basis,
    stack: Stack,
    selection: Selection,
    fit: LinearFit,
    before: dict[str, Windows],
    after: dict[str, Windows],
    twin: bool = True,
) -> list[Finding]:
    flight = basis.flight
    X_all, off_all = combined(selection.terms, stack.n)
    nuisance = nuisance_mask(selection.terms)
    after_rms = heldout_rms(stack, X_all, off_all, nuisance)
    # The nominal model gets the same nuisance, set on each held-out block by its own data
    # as the accepted model's is: compared with the bare nominal model, blade flapping's
    # spline of the slow moments (one column per 4 s of flight and axis, a fifth of them
    # fitted to the block itself) counted its in-sample fit as held-out improvement.
    nominal_rms = heldout_rms(stack, X_all[:, nuisance], None, np.ones(int(nuisance.sum()), bool))
    findings = []
    k = 0
    # The joint fit of the accepted terms, as the caller made it (its robust covariance is
    # the costliest product of one fit).
    beta, cov = fit.beta, fit.cov_hac
    for term, scored, tie in zip(selection.terms, selection.scores, selection.ties, strict=True):
        cand = term.cand
        nb = term.X.shape[1]
        b = beta[k : k + nb]
        se = np.sqrt(np.maximum(np.diag(cov)[k : k + nb], 0.0))
        k += nb
        params, unc = cand.parameters(basis, term.theta, b, se, term.theta_se)
        channels = set()
        for col in term.design.linear:
            channels |= {c for c in col if c in stack.preps}
        if term.design.offset:
            channels |= {c for c in term.design.offset if c in stack.preps}
        channels = sorted(channels, key=lambda c: list(stack.names).index(c))
        fit_before = {c: nominal_rms[c] for c in channels}
        fit_after = {c: after_rms[c] for c in channels}
        lead = cand.channel
        if lead not in fit_before and channels:
            # The candidate's usual channel is missing from this flight (no rest after the
            # landing, say): lead with the channel its fit improves most.
            lead = min(channels, key=lambda c: fit_after[c] / max(fit_before[c], 1e-300))
        where = _where(flight, before.get(lead))
        if lead not in before and lead in basis.channels:
            # A channel of one window (the take-off's compass channels): name the window.
            t = basis.channels[lead].t_s
            where = f"in {t.min():.0f}-{t.max():.0f} s"
        tests = {
            "chi2_gain": scored.chi2_gain,
            "ic_gain": scored.ic_gain,
            "robust_wald": scored.wald,
            "cv_gain": float(np.sum(scored.cv_gains)),
        }
        text = (
            f"{cand.label}: {_first_sentence(cand.__doc__ or '')} "
            f"Fitted {_fmt_params(params, unc)}. It shows in {', '.join(channels)}, {where}; "
            f"on held-out time blocks the residual RMS of {lead} goes from "
            f"{fit_before.get(lead, float('nan')):.4g} to {fit_after.get(lead, float('nan')):.4g}"
            f" {basis.channels[lead].unit if lead in basis.channels else ''} "
            f"(chi-square gain {scored.chi2_gain:.0f}, robust Wald {scored.wald:.0f}, "
            f"held-out gain {float(np.sum(scored.cv_gains)):.0f})."
        )
        if "_thrust_loss_at_end" in params:
            text += f" That is {100 * params['_thrust_loss_at_end']:.1f} % thrust lost by the end."
        if "_change_time_s" in params:
            text += f" The change happens at about {params['_change_time_s']:.0f} s."
        text += cand.remarks(basis, params)
        tie = [*tie, *(t for t in cand.unrevealed_ties(basis) if t not in tie)]
        # The registry's ties and their command scripts are the thesis twin's.
        tie = _with_unrevealed_ties(basis, cand.effect, tie) if twin else tie
        experiments = _experiments(cand.label, tie) if twin else []
        if tie:
            text += f" From this flight it cannot be told apart from {', '.join(tie)}: {cand.hint}."
        for exp in experiments:
            text += (
                f" The experiment that separates {' and '.join(exp['separates'])}: "  # type: ignore[arg-type]
                f"{exp['reason']}."
            )
        findings.append(
            Finding(
                effect=cand.effect,
                variant=cand.variant,
                parameters=params,
                uncertainty=unc,
                explanation=text,
                fit_before=fit_before,
                fit_after=fit_after,
                channel=lead,
                variable=cand.variable,
                where=where,
                tests=tests,
                indistinguishable_from=tie,
                sim_effects=cand.sim_spec(params),
                experiments=experiments,
            )
        )
    return findings


def _effect_of(label: str) -> str:
    return label.split(" (")[0]


def _file_label(label: str) -> str:
    """``effect (variant)`` -> ``effect_variant``, for a file name."""
    return label.replace(" (", "_").replace(")", "").replace(" ", "_")


def _with_unrevealed_ties(basis: Basis, effect: str, tie: list[str]) -> list[str]:
    """``tie`` plus the effects the registry says this flight cannot tell ``effect`` from."""
    out = list(tie)
    for t in BY_ID[effect].ties:
        if t.unrevealed is not None and t.unrevealed(basis) and t.other not in out:
            out.append(t.other)
    return out


def _experiments(cand_label: str, tie: list[str]) -> list[dict[str, object]]:
    """The registry's separating experiment for each effect the candidate is tied with
    (two variants of one effect, such as the range finder's scale and offset, are named by
    their labels)."""
    effect = _effect_of(cand_label)
    out: list[dict[str, object]] = []
    seen = set()
    for label in tie:
        other = _effect_of(label)
        t = tie_between(effect, other)
        if t is None or other in seen:
            continue
        seen.add(other)
        exp = t.experiment()
        pair = [cand_label, label] if other == effect else [effect, other]
        out.append(
            {
                "separates": pair,
                "name": exp.name,
                "reason": exp.reason,
                "set_down_heading_deg": exp.set_down_heading_deg,
                "script": None,
            }
        )
    return out


#: A tie of what the flight cannot measure: the result's ``ties`` entry, the experiment
#: that would measure it, and the finding experiments (dicts) that share its script.
UnmeasuredTie = tuple[dict[str, object], Experiment, list[dict[str, object]]]


def _unmeasured_ties(basis: Basis, findings: list[Finding]) -> list[UnmeasuredTie]:
    """Each effect's :class:`~quadgs.analyzer.effect_analysis.Unmeasured` on this flight.

    A finding of the very candidate (a compass offset read on an assumed north set-down)
    carries the tie too, in its text and experiments; a finding already tied with it (a
    range offset tied with the scale) names the tie itself, and the entry points to it.
    """
    out: list[UnmeasuredTie] = []
    for analysis in THESIS_BY_ID.values():
        found = analysis.unmeasured(basis) if analysis.unmeasured is not None else None
        if found is None:
            continue
        label, other = found.effects
        labels = [f"{f.effect} ({f.variant})" if f.variant else f.effect for f in findings]
        if not found.beside_finding and label in labels:
            continue
        exp = found.experiment()
        entry: dict[str, object] = {
            "effects": [label, other],
            "reason": found.reason,
            "name": exp.name,
            "set_down_heading_deg": exp.set_down_heading_deg,
            "script": None,
            "finding": None,
        }
        shared: list[dict[str, object]] = []
        for f, f_label in zip(findings, labels, strict=True):
            if f_label == label:
                entry["finding"] = f_label
                f.explanation += f" This flight cannot tell it from {other}: {found.reason}."
                shared.append(
                    {
                        "separates": [label, other],
                        "name": exp.name,
                        "reason": found.reason,
                        "set_down_heading_deg": exp.set_down_heading_deg,
                        "script": None,
                    }
                )
                f.experiments.append(shared[-1])
            elif label in f.indistinguishable_from and entry["finding"] is None:
                entry["finding"] = f_label
        out.append((entry, exp, shared))
    return out


def _write_experiments(
    report_dir: Path, findings: list[Finding], unmeasured: list[UnmeasuredTie]
) -> list[str]:
    """Write each finding's separating experiments and each unmeasured tie's experiment as
    CMDS.csv files (one file per experiment and effect); returns their names."""
    report_dir.mkdir(parents=True, exist_ok=True)
    names = []
    written: dict[tuple[str, str], str] = {}
    for f in findings:
        for exp in f.experiments:
            a, b = exp["separates"]  # type: ignore[misc]
            t = tie_between(_effect_of(str(a)), _effect_of(str(b)))
            if t is None:
                # An unmeasured tie's (the set-down heading is no effect): written below.
                continue
            name = f"experiment_{_file_label(str(a))}_vs_{_file_label(str(b))}.csv"
            experiment = t.experiment()
            experiment.write(report_dir / name)
            exp["script"] = name
            names.append(name)
            for label in (str(a), str(b)):
                written[(label, experiment.name)] = name
    for entry, experiment, shared in unmeasured:
        label = str(entry["effects"][0])  # type: ignore[index]
        name = written.get((label, experiment.name))
        if name is None:
            name = f"experiment_{_file_label(label)}_{experiment.name}.csv"
            experiment.write(report_dir / name)
            names.append(name)
        for d in (entry, *shared):
            d["script"] = name
    return names


def _unexplained(
    flight: Flight, after: dict[str, Windows], variables: dict[str, np.ndarray]
) -> list[dict[str, object]]:
    out = []
    n_tests = len(after) * len(variables)
    for name, win in after.items():
        dep = dependence(win, variables)
        hits = [
            (v, d)
            for v, d in dep.items()
            if d["p"] * n_tests < UNEXPLAINED_P and d["spread"] > MATERIAL[name]
        ]
        if not hits:
            continue
        var, d = max(hits, key=lambda h: h[1]["chi2"])
        out.append(
            {
                "channel": name,
                "variable": var,
                "size": d["spread"],
                "unit": WINDOW_UNITS[name],
                "chi2": d["chi2"],
                "description": (
                    f"Unexplained: the {WINDOW_MEANING[name]} residual ({name}) still depends "
                    f"on {var} [{VARIABLE_UNITS[var]}] after the accepted model (a binned "
                    f"model of it gains chi-square {d['chi2']:.0f} on {d['dof']:.0f} degrees "
                    f"of freedom; bins differ by up to {d['spread']:.3g} {WINDOW_UNITS[name]}). "
                    "No candidate of the library explains it."
                ),
            }
        )
    return out


def _candidate_table(selection: Selection) -> list[dict[str, object]]:
    if not selection.rounds:
        return []
    rows = []
    for s in selection.rounds[0]:
        rows.append(
            {
                "candidate": s.term.cand.label,
                "chi2_gain": s.chi2_gain,
                "ic_gain": s.ic_gain,
                "result": "accepted"
                if s.accepted and s.reason == "" and s.wald
                else s.reason or "not tested (a stronger candidate came first)",
            }
        )
    return rows

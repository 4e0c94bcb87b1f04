"""The report's tables as text: Markdown, CSV and LaTeX, rendered in memory (:func:`table_files`).

With several results directories (a merged report) every row says which directory it came from (a
``source`` column after ``method``) and ``runs.md`` lists runs by their directory; a single directory's
tables have no such column.
"""

from __future__ import annotations

import csv
import io
import math

from reskill_bench.analysis.claims import (INCONCLUSIVE, LEVEL, NOT_MEASURABLE, NOT_SUPPORTED, PAPER_SPEEDUP,
                                          SUPPORTED, pct, to_decide)
from reskill_bench.analysis import stats
from reskill_bench.analysis.cells import ALL, LEVELS, ROLE_NAMES, Cell, Report, ablation_labels, status_counts
from reskill_bench.analysis.shift import axes_of


def fmt_num(v: float, digits: int = 2) -> str:
    if v is None or math.isnan(v):
        return "n/a"
    if math.isinf(v):
        return "inf" if v > 0 else "-inf"
    return f"{v:.{digits}f}"


def fmt_steps(v: float) -> str:
    """Env steps compactly: 1500 -> '1500', 120000 -> '120k', 1.5e6 -> '1.50M'; inf -> 'not reached'."""
    if math.isnan(v):
        return "n/a"
    if math.isinf(v):
        return "not reached"
    if v >= 1e6:
        return f"{v / 1e6:.2f}M"
    if v >= 1e4:
        return f"{v / 1e3:.0f}k"
    return f"{v:.0f}"


def _ci(e: stats.Estimate, f=fmt_num) -> str:
    if math.isnan(e.value):
        return "n/a"
    if math.isinf(e.value) and math.isinf(e.lo):
        return f(e.value)  # every replicate censored: no interval to show
    bound = (lambda v: "inf" if math.isinf(v) else f(v)) if f is fmt_steps else f
    side = f"{e.bound} " if e.bound else ""  # "< 0.20": censoring leaves only a bound (stats.steps_ratio_ci)
    return f"{side}{f(e.value)} [{bound(e.lo)}, {bound(e.hi)}]"


def _pct(level: float) -> str:
    return f"{level * 100:.0f} %"


def _steps_cell(c: Cell, lv: float) -> str:
    k, n = c.reached[lv]
    return f"{_ci(c.steps[lv], fmt_steps)} ({k}/{n})" if n else "n/a"


def _ratio_cell(c: Cell, lv: float) -> str:
    r = c.ratio[lv]
    return "reference" if r is None else _ci(r)


def _source(rep: Report, label: str) -> list[str]:
    """The source cell of a row: the directory it came from (nothing for a single directory)."""
    return [rep.row_source[label]] if rep.merged else []


def main_rows(rep: Report) -> tuple[list[str], list[list[str]]]:
    """The main table as text cells: header and one row per (task, method), aggregated rows last."""
    header = ["task", "method", *(["source"] if rep.merged else []), "runs", "final success IQM [95% CI]"]
    for lv in LEVELS:
        header += [f"steps to {_pct(lv)} median [CI] (reached)", f"ratio to {rep.reference} [CI]"]
    header += ["AUC IQM [CI]", "meaningful-skill ratio IQM [CI]"]
    rows = []
    for c in rep.cells:
        row = [c.task, c.label, *_source(rep, c.label), str(c.n), _ci(c.final) if c.n else "n/a"]
        for lv in LEVELS:
            row += [_steps_cell(c, lv), _ratio_cell(c, lv)]
        row += [_ci(c.auc), "-" if c.meaningful is None else _ci(c.meaningful)]
        rows.append(row)
    return header, rows


def ablation_rows(rep: Report) -> tuple[list[str], list[list[str]]]:
    """The paper's ablation table, aggregated over tasks, for the rows of the flagship and its ablations (and
    their variants, :func:`~.cells.ablation_labels`): a role's row is named by its role (:data:`ROLE_NAMES`), with
    its label unless it is the flagship run under its base method's own name."""
    header = ["configuration", *(["source"] if rep.merged else []),
              "sample efficiency: AUC IQM [CI]; steps to 50 % (reached)",
              "asymptotic performance: final success IQM [CI]", "meaningful skills: ratio IQM [CI]"]
    rows = []
    role_of = {label: role for role, label in rep.info.roles.named().items() if role in ROLE_NAMES}
    for label in ablation_labels(rep.info):
        c = rep.cell(ALL, label)
        role = role_of.get(label)
        name = label if role is None else ROLE_NAMES[role]
        if role is not None and (role != "flagship" or label != rep.info.methods[label]):
            name = f"{name} (`{label}`)"
        eff = f"{_ci(c.auc)}; {_steps_cell(c, 0.5)}"
        rows.append([name, *_source(rep, label), eff, _ci(c.final) if c.n else "n/a",
                     "-" if c.meaningful is None else _ci(c.meaningful)])
    return header, rows


def markdown(header: list[str], rows: list[list[str]]) -> str:
    esc = lambda s: s.replace("|", "\\|")  # noqa: E731
    lines = ["| " + " | ".join(map(esc, header)) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    lines += ["| " + " | ".join(map(esc, r)) + " |" for r in rows]
    return "\n".join(lines) + "\n"


_TEX = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#", "_": r"\_", "{": r"\{",
        "}": r"\}", "~": r"\textasciitilde{}", "^": r"\textasciicircum{}", "`": "",
        # in OT1-encoded text "<" and ">" print as inverted punctuation; the bounds of censored ratios need them
        "<": r"\textless{}", ">": r"\textgreater{}"}


def latex(header: list[str], rows: list[list[str]], caption: str) -> str:
    """A booktabs ``tabular`` (needs ``\\usepackage{booktabs}``), every cell escaped."""
    esc = lambda s: "".join(_TEX.get(ch, ch) for ch in s)  # noqa: E731
    out = [r"\begin{table}[t]", r"\centering", r"\small", f"\\caption{{{esc(caption)}}}",
           r"\begin{tabular}{" + "l" * len(header) + "}", r"\toprule",
           " & ".join(esc(h) for h in header) + r" \\", r"\midrule"]
    out += [" & ".join(esc(c) for c in r) + r" \\" for r in rows]
    out += [r"\bottomrule", r"\end{tabular}", r"\end{table}"]
    return "\n".join(out) + "\n"


def _num(v: float | None) -> str:
    """A number for CSV: 6 significant digits, 'inf' for censored, empty for undefined."""
    if v is None or math.isnan(v):
        return ""
    return "inf" if math.isinf(v) else f"{v:.6g}"


def main_csv(rep: Report) -> str:
    """The main table with every number in its own column (machine-readable)."""
    cols = ["task", "method", *(["source"] if rep.merged else []), "runs", "final_iqm", "final_lo", "final_hi"]
    for lv in LEVELS:
        p = f"{lv * 100:.0f}"
        cols += [f"steps{p}_median", f"steps{p}_lo", f"steps{p}_hi", f"reached{p}", f"runs{p}",
                 f"ratio{p}", f"ratio{p}_lo", f"ratio{p}_hi", f"ratio{p}_bound"]
    cols += ["auc_iqm", "auc_lo", "auc_hi", "auc_runs", "meaningful_iqm", "meaningful_lo", "meaningful_hi"]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols + ["reference"])
    for c in rep.cells:
        row = [c.task, c.label, *_source(rep, c.label), c.n, _num(c.final.value), _num(c.final.lo),
               _num(c.final.hi)]
        for lv in LEVELS:
            s, r = c.steps[lv], c.ratio[lv]
            row += [_num(s.value), _num(s.lo), _num(s.hi), *c.reached[lv]]
            row += ["", "", "", ""] if r is None else [_num(r.value), _num(r.lo), _num(r.hi), r.bound]
        row += [_num(c.auc.value), _num(c.auc.lo), _num(c.auc.hi), c.n_auc]
        m = c.meaningful
        row += ["", "", ""] if m is None else [_num(m.value), _num(m.lo), _num(m.hi)]
        w.writerow(row + [rep.reference])
    return buf.getvalue()


def _where(rep: Report, r) -> str:
    """A run's directory relative to its results directory, prefixed by that directory when merged."""
    return f"{r.source}/{r.path.as_posix()}" if rep.merged else r.path.as_posix()


def runs_rows(rep: Report) -> tuple[list[str], list[list[str]]]:
    header = ["task", "method", *(["source"] if rep.merged else []), "seed", "status", "final success",
              "evaluations", "last env steps", "note"]
    rows = []
    for r in rep.runs:
        note = r.reason
        if r.status == "complete" and r.steps.size and r.steps[-1] < rep.grid[-1]:
            note = f"curve ends at {r.steps[-1]:.0f} < {rep.grid[-1]:.0f} env steps: no AUC (never extrapolated)"
        done = r.status == "complete"
        rows.append([r.task, r.label, *([r.source] if rep.merged else []), str(r.seed), r.status,
                     fmt_num(r.final_success) if done else "", str(r.steps.size) if done else "",
                     f"{r.steps[-1]:.0f}" if done else "", note])
    return header, rows


def runs_markdown(rep: Report) -> str:
    counts = status_counts(rep)
    text = [f"# Runs of sweep `{rep.info.name}`", "",
            f"{len(rep.runs)} trials in the spec: {counts['complete']} complete (used), {counts['failed']} failed, "
            f"{counts['damaged']} damaged, {counts['missing']} missing (failed, damaged and missing runs are not "
            f"in the statistics).", ""]
    for status, what in (("failed", "Failed"), ("damaged", "Damaged (the file, and what is wrong with it)"),
                         ("missing", "Missing")):
        bad = [r for r in rep.runs if r.status == status]
        if bad:
            text.append(f"{what}:")
            text += [f"- `{_where(rep, r)}`: {r.reason}" for r in bad]
            text.append("")
    if rep.extra:
        text.append("On disk but not in the spec (not used):")
        text += [f"- `{p}`" for p in rep.extra]
        text.append("")
    text += ["## Every trial", "", markdown(*runs_rows(rep))]
    return "\n".join(text)


def _sources_text(rep: Report) -> str:
    """For a merged report: which directories, under which protocol (empty for one directory)."""
    if not rep.merged:
        return ""
    lines = []
    for s in rep.sources:
        rows = ", ".join(f"`{lab}`" for lab, src in rep.row_source.items() if src == str(s.path))
        commits = sorted({r.commit for r in rep.runs if r.source == str(s.path) and r.commit})
        lines.append(f"- `{s.path}`: sweep `{s.info.name}`, {len(s.info.tasks)} task(s), {len(s.info.seeds)} "
                     f"seed(s), rows {rows}; runs made at commit(s) {', '.join(commits) or 'not recorded'}")
    return ("Merged from these results directories (checked to share the budget, the evaluation protocol and, "
            "on shared tasks, what the runs recorded about the task definition, simulator and harness; a row "
            "label two directories use is suffixed `@<sweep>`):\n\n" + "\n".join(lines) + "\n\n")


def claims_markdown(rep: Report) -> str:
    """The paper's claims against the sweep (:mod:`reskill_bench.analysis.claims`), one row per claim and task."""
    info = rep.info
    note = (f"Each claim of the ReSkill paper against {'sweeps' if rep.merged else 'sweep'} `{info.name}` "
            f"({len(info.tasks)} task(s), {len(info.seeds)} seed(s), {info.env_steps} env steps a run), with "
            f"stratified-bootstrap 95 % CIs over seeds. Verdicts follow a fixed rule on the CI: `{SUPPORTED}` "
            f"(the CI is on the paper's side), `{NOT_SUPPORTED}` (the CI excludes the paper's figure), "
            f"`{INCONCLUSIVE}` (the CI straddles the line), `{NOT_MEASURABLE}` (no figure within the budget, "
            f"or every run of both arms of an ablation at 0: a floor, where P is 0.5 by ties alone). "
            f"Speed-up: supported when ReSkill's steps to {pct(LEVEL)} over SPiRL's has a CI below 1 that does not "
            f"exclude 1/{PAPER_SPEEDUP[0]:.0f}; not supported when its low end is above 1/{PAPER_SPEEDUP[0]:.0f}. "
            f"Ablations: P(ReSkill > ablation) with its CI above 0.5 (supported) or at most 0.5 (not supported); "
            f"an inconclusive one says how many seeds per task and arm would decide it if P stayed where it is "
            f"(the CI's half-width towards 0.5 shrunk as 1 / sqrt(seeds): a planning figure, not a power "
            f"analysis).")
    header = ["claim", "task", "paper", "measured here", "verdict"]
    rows = [[r.claim, r.task, r.paper, r.measured, r.verdict] for r in rep.claims]
    title = f"# The paper's claims, {'sweeps' if rep.merged else 'sweep'} `{info.name}`"
    return f"{title}\n\n{note}\n\n" + markdown(header, rows)


def _level_cells(level, known: bool) -> list[str]:
    """The demonstrator and oracle cells of a level (none when the axis has no levels.json entry)."""
    if not known:
        return []
    if level is None:
        return ["n/a", "n/a"]
    return [fmt_num(level.demonstrator), "-" if level.oracle is None else fmt_num(level.oracle)]


def _shift_note(rep: Report) -> str:
    pair = next((r.pair for r in rep.dose if r.pair), None)
    episodes = sorted({r.level.episodes for r in rep.dose if r.level is not None})
    text = ("How final success changes as a shift grows more severe. The sweep runs a base task at several "
            "levels of one parameter (its variants `BASE@PARAM=VALUE`); each section below is one such axis, with "
            "a row per level in the order the spec lists them. A method's cell is the IQM of the final success "
            "(the success rate at a run's last evaluation) of its complete runs at that level, with a "
            "stratified-bootstrap 95 % CI over seeds and, in parentheses, how many complete runs it pools "
            "(`-`: the spec does not run the method at that level).")
    if pair:
        me, other = pair
        text += (f" P({me} > {other}) is the chance that a run of `{me}` at the level ends with a higher final "
                 f"success than a run there of `{other}` (ReSkill without its residual policy), a tie counting half, "
                 f"with its bootstrap 95 % CI. The verdict, on whether the residual policy helps at that level, "
                 f"is read off that CI alone: `{SUPPORTED}` when its lower end is above 0.5, `{NOT_SUPPORTED}` "
                 f"when its upper end is 0.5 or below, `{INCONCLUSIVE}` when it holds 0.5 and reaches above it, "
                 f"`{NOT_MEASURABLE}` when either row has no complete run at the level or every run of both ends at 0 "
                 f"(a floor: P is 0.5 by ties alone). Beside an `{INCONCLUSIVE}` "
                 f"verdict, the seeds per arm that would decide it if P stayed where it is: the CI's half-width "
                 f"towards 0.5 shrunk as 1 / sqrt(seeds) until it no longer reaches 0.5 (a planning figure, "
                 f"not a power analysis).")
    if episodes:
        over = f"{episodes[0]} episodes a level" if len(episodes) == 1 else "the episodes its levels.json states"
        text += (f" Demonstrator and oracle: the success of the task's scripted demonstrator and of the skill "
                 f"model's oracle at the level, measured apart from the sweep over {over} (`levels.json`; `-`: no "
                 f"skill model applies, n/a: the level was not measured).")
    return text


def _verdict(r) -> str:
    if r.verdict != INCONCLUSIVE:
        return r.verdict
    return f"{INCONCLUSIVE} ({to_decide(r.seeds_to_decide, 'arm')})"


def shift_markdown(rep: Report) -> str:
    """The dose-response table (:mod:`reskill_bench.analysis.shift`): a section per severity axis, a row per
    level."""
    kind = "sweeps" if rep.merged else "sweep"
    text = [f"# Dose-response, {kind} `{rep.info.name}`", "", _shift_note(rep), ""]
    for base, param, rows in axes_of(rep.dose):
        labels = [m for m in rep.info.methods if any(m in r.final for r in rows)]
        known = any(r.level is not None for r in rows)
        pair = next((r.pair for r in rows if r.pair), None)
        header = [param, *(["demonstrator success", "oracle success"] if known else []),
                  *(f"{m} final success IQM [95% CI] (runs)" for m in labels)]
        if pair:
            header += [f"P({pair[0]} > {pair[1]}) [95% CI]", "verdict"]
        body = []
        for r in rows:
            row = [repr(r.value), *_level_cells(r.level, known)]
            row += [("-" if m not in r.final else f"{_ci(r.final[m]) if r.n[m] else 'n/a'} ({r.n[m]})")
                    for m in labels]
            if pair:
                row += ["n/a", NOT_MEASURABLE] if r.improvement is None else [_ci(r.improvement), _verdict(r)]
            body.append(row)
        text += [f"## `{base}`: {param}", "", markdown(header, body)]
    return "\n".join(text)


def shift_csv(rep: Report) -> str:
    """The dose-response rows, one per (level, method), every number in its own column."""
    cols = ["base", "param", "value", "task", "method", *(["source"] if rep.merged else []), "runs", "final_iqm",
            "final_lo", "final_hi", "improvement_of", "improvement", "improvement_lo", "improvement_hi", "verdict",
            "seeds_to_decide", "demonstrator", "oracle", "ratio", "ratio_lo", "ratio_hi", "skill_model", "episodes"]
    out = [cols]
    for r in rep.dose:
        p, lv = r.improvement, r.level
        pair = ["", "", "", "", "", ""]
        if r.pair and p is not None:
            pair = [f"{r.pair[0]} > {r.pair[1]}", _num(p.value), _num(p.lo), _num(p.hi), r.verdict,
                    "" if r.seeds_to_decide is None else r.seeds_to_decide]
        ci = lv.ratio_ci if lv is not None and lv.ratio_ci else (None, None)
        level = ["", "", "", "", "", "", ""] if lv is None else [
            _num(lv.demonstrator), _num(lv.oracle), _num(lv.ratio), _num(ci[0]), _num(ci[1]), lv.skill_model or "",
            lv.episodes]
        for m in rep.info.methods:
            if m in r.final:
                e = r.final[m]
                out.append([r.base, r.param, repr(r.value), r.task, m, *_source(rep, m), r.n[m], _num(e.value),
                            _num(e.lo), _num(e.hi), *pair, *level])
    return _csv(out)


def _csv(rows: list[list[str]]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(rows)
    return buf.getvalue()


def table_files(rep: Report) -> dict[str, bytes]:
    """``tables/{main,ablation}.{md,csv,tex}``, ``tables/summary.{md,tex}`` (the rows over all tasks),
    ``tables/claims.md``, ``tables/shift.{md,csv}`` (only for a sweep with a severity axis) and
    ``tables/runs.{md,csv}``, by path relative to the report's output directory."""
    files: dict[str, bytes] = {}

    def put(name: str, text: str) -> None:
        files[f"tables/{name}"] = text.encode()

    info = rep.info
    kind = "Sweeps" if rep.merged else "Sweep"
    note = (f"{kind} `{info.name}`: {len(info.tasks)} task(s), {len(info.seeds)} seed(s), {info.env_steps} env "
            f"steps, evaluation every {info.eval_every} steps over {info.eval_episodes} episodes. IQM with "
            f"stratified-bootstrap 95 % CIs over seeds; steps to a success level are censored medians "
            f"(`not reached`: half or more of the runs never got there; reached k/n counts them); ratios are "
            f"the method's median steps over those of `{rep.reference}` (below 1: faster; `< r` or `> r`: a bound, "
            f"where one side's median did not reach the level and the env steps it was evaluated to stand in "
            f"for its steps, the CI then taking the censored runs at either extreme; n/a when neither "
            f"reaches the level). Task `all`: the IQMs are over every run of every task pooled; the steps "
            f"medians are the median over tasks of each task's median (rliable's aggregate median, with the "
            f"per-task mean replaced by the censored median).")
    sources = _sources_text(rep)
    header, rows = main_rows(rep)
    put("main.md", f"# Results of {kind.lower()} `{info.name}`\n\n{sources}{note}\n\n" + markdown(header, rows))
    put("main.csv", main_csv(rep))
    put("main.tex", latex(header, rows, f"Results of {kind.lower()} {info.name}. {note}"))
    # the aggregate rows alone: the headline table (for a README)
    agg = [r[1:] for r in rows if r[0] == ALL]
    put("summary.md", f"# {kind} `{info.name}`, all tasks\n\n{sources}{note}\n\n" + markdown(header[1:], agg))
    put("summary.tex", latex(header[1:], agg, f"{kind} {info.name}, all tasks. {note}"))
    header, rows = ablation_rows(rep)
    if rows:
        abl_note = ("Aggregated over all tasks. Sample efficiency: normalised area under the success curve "
                    "(higher learns faster) and the median steps to 50 % success (over tasks, of the per-task "
                    "censored medians); asymptotic performance: success rate at the last evaluation; "
                    "meaningful skills: fraction of skills begun early in training that move the object more "
                    "than the threshold.")
        put("ablation.md", f"# Ablations of ReSkill, {kind.lower()} `{info.name}`\n\n{abl_note}\n\n"
            + markdown(header, rows))
        put("ablation.csv", _csv([header, *rows]))
        put("ablation.tex", latex(header, rows, f"Ablations of ReSkill, {kind.lower()} {info.name}. {abl_note}"))
    if rep.claims:
        put("claims.md", claims_markdown(rep))
    if rep.dose:
        put("shift.md", shift_markdown(rep))
        put("shift.csv", shift_csv(rep))
    put("runs.md", runs_markdown(rep))
    header, rows = runs_rows(rep)
    put("runs.csv", _csv([header, *rows]))
    return files


__all__ = ["fmt_num", "fmt_steps", "latex", "main_csv", "main_rows", "markdown", "runs_markdown", "runs_rows",
           "shift_csv", "shift_markdown", "table_files"]

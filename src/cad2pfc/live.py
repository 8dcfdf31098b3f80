"""The CLI's live progress display (rich); used only by the :mod:`cad2pfc.cli` package.

One :class:`LiveProgress` covers a whole script: total cycles, the stage the replay observes
(:meth:`cad2pfc.replay.cycling.CyclingMixin.stage_now`: command categories and wall motion, never
template text; ``expansion: radius change k`` gets ``of n`` when the plan's stage count is known),
the FISH function running, the script's last printed line, elapsed time and the last mean
unbalanced-force ratio. It draws on stderr only when stderr is a terminal (or when forced), is
transient (it disappears when the replay ends) and leaves one summary line behind.
"""

from __future__ import annotations

from typing import Any


def stderr_console(force: bool | None = None) -> Any:
    from rich.console import Console

    return Console(stderr=True, force_terminal=force, highlight=False, soft_wrap=False)


class LiveProgress:
    """A rich ``Live`` display fed by the replay's ``progress`` callback."""

    def __init__(
        self, title: str, planned_stages: int | None = None, force: bool | None = None
    ) -> None:
        from rich.live import Live

        self.title = title
        self.planned = planned_stages
        self.console = stderr_console(force)
        self.last: Any = None
        self.live = Live(
            self._render(),
            console=self.console,
            transient=True,
            refresh_per_second=4,
            redirect_stdout=False,
            redirect_stderr=False,
        )

    def __enter__(self) -> LiveProgress:
        self.live.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.live.stop()
        p = self.last
        if p is not None:
            self.console.print(
                f"{self.title}: {p.total:,} cycles, {p.elapsed:.1f} s; last stage: "
                f"{self._stage(p)}; ratio {p.unbalanced:.2e}",
                markup=False,
            )

    def __call__(self, p: Any) -> None:
        self.last = p
        self.live.update(self._render())

    def _stage(self, p: Any) -> str:
        stage = p.stage or "cycling"
        if self.planned and stage.startswith("expansion: radius change"):
            stage += f" of {self.planned}"
        return stage

    def _render(self) -> Any:
        from rich.table import Table
        from rich.text import Text

        p = self.last
        t = Table.grid(padding=(0, 2))
        t.add_column(style="bold cyan", no_wrap=True)
        t.add_column(no_wrap=True, overflow="ellipsis")
        if p is None:
            t.add_row(self.title, "starting (numba kernels load or compile)")
            return t
        t.add_row(
            self.title,
            Text(f"{p.total:>12,} cycles   {p.elapsed:7.1f} s   ratio {p.unbalanced:.2e}"),
        )
        t.add_row("stage", Text(self._stage(p), style="bold"))
        if p.fish:
            t.add_row("FISH", Text(f"{p.fish}  ({p.where})"))
        else:
            t.add_row("at", Text(p.where))
        if p.message:
            t.add_row("printed", Text(p.message[:160]))
        return t

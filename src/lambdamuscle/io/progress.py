"""Progress bars and summary tables on the terminal (rich)."""

from __future__ import annotations

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

console = Console(stderr=True)


class StepProgress:
    """A progress bar over simulated (pseudo) time showing step and Newton iterations."""

    def __init__(self, title: str, t_end: float):
        self.t_end = t_end
        self._progress = Progress(
            TextColumn("[bold]{task.description}"), BarColumn(),
            TextColumn("t = {task.completed:.4g}/{task.total:.4g}"),
            TextColumn("{task.fields[info]}"), TimeElapsedColumn(), console=console,
            transient=False,
        )
        self._task = self._progress.add_task(title, total=t_end, info="")

    def __enter__(self):
        self._progress.start()
        return self

    def __exit__(self, *exc):
        self._progress.stop()

    def step(self, rec) -> None:
        self._progress.update(self._task, completed=rec.time,
                              info=f"step {rec.step}, {rec.iterations} Newton it.")


def print_summary(title: str, rows: dict) -> None:
    table = Table(title=title, show_header=False)
    for key, value in rows.items():
        table.add_row(str(key), str(value))
    Console().print(table)

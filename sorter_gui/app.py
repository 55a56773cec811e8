"""Composition root: config → backends → cell services → main window (``sorter-gui``)."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from sorter_gui import cli_common, paths
from sorter_gui.cli_common import number
from sorter_gui.hardware.exit_guard import ExitGuard, signal_name
from sorter_gui.log import setup_logging

log = logging.getLogger(__name__)
PROG = "sorter-gui"


def build_parser() -> argparse.ArgumentParser:
    p = cli_common.make_parser(
        PROG,
        "The sorting cell's operator window. Settings saved from it go to the --config file, "
        f"else to {paths.config_file()}; job records to {paths.records_file()} (unless the "
        f"config sets job.records); the log to {paths.log_file(PROG)}.",
        config_help=f"config TOML (default: {paths.config_file()} if it exists, else the "
        "shipped simulated cell)",
    )
    p.add_argument("--sim", action="store_true", help="use the simulated camera and arm")
    p.add_argument("--start-job", action="store_true", help="start a sorting job at once")
    p.add_argument(
        "--opcua",
        action="store_true",
        help="serve the cell over OPC UA ([opcua] endpoint; needs the [line] extra)",
    )
    p.add_argument(
        "--quit-after",
        type=number(0.0, 7 * 86_400.0),
        default=None,
        metavar="S",
        help="close the window after S s (with --start-job: or when the job ends)",
    )
    p.add_argument(
        "--screenshot",
        type=Path,
        default=None,
        metavar="PNG",
        help="with --quit-after: save an image of the window here before closing",
    )
    return p


def show_startup_error(text: str, quit_after: float | None = None) -> None:
    """The reason the window cannot start, in a dialog (it closes itself after ``quit_after``
    seconds when that is given, for scripted runs)."""
    from PySide6.QtCore import QTimer

    box = startup_error_box(text)
    if quit_after is not None:
        QTimer.singleShot(int(quit_after * 1000), box.reject)
    log.info("startup error shown in a dialog")
    box.exec()


def startup_error_box(text: str):  # -> QMessageBox (PySide6 is imported lazily)
    from PySide6.QtWidgets import QMessageBox

    return QMessageBox(QMessageBox.Icon.Critical, "sorter-gui cannot start", text)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        log_file = cli_common.log_file(args, PROG, by_default=True)
        if args.screenshot is not None:
            if args.quit_after is None:
                raise cli_common.UsageError("--screenshot goes with --quit-after")
            cli_common.output_file(args.screenshot, "--screenshot")
    except cli_common.UsageError as exc:
        return cli_common.fail(PROG, exc)
    setup_logging(cli_common.log_level(args, logging.INFO), log_file)
    # deferred: Qt and the window load once the arguments are good (--help answers without them)
    from PySide6.QtCore import QByteArray, QSettings, QTimer
    from PySide6.QtWidgets import QApplication

    from sorter_gui.cell.backends import build_cell, force_sim
    from sorter_gui.cell.services import make_services
    from sorter_gui.config import ConfigError
    from sorter_gui.user_config import load_config
    from sorter_gui.widgets.main_window import MainWindow
    from sorter_gui.widgets.resume_prompt import ResumePrompt
    from sorter_gui.widgets.roles import install_roles

    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("sorter-gui")
    try:
        config, source = load_config(args.config)
        if args.sim:
            config = force_sim(config)
        parts = build_cell(config)
        # the shipped config stays as shipped: settings saved from it go to the user's own file
        # (make_services opens, and so checks, the job records)
        services = make_services(parts, source.save_path, config_source=source.path)
    except (ConfigError, OSError, RuntimeError, MemoryError) as exc:
        text = (
            "not enough memory for the configured sizes (camera.width x camera.height)"
            if isinstance(exc, MemoryError)
            else str(exc)
        )
        print(f"{PROG}: {text}", file=sys.stderr)
        show_startup_error(text, args.quit_after)
        return 2
    window = MainWindow(services)
    install_roles(window, ask=args.quit_after is None)  # operator mode; engineer by PIN
    app.aboutToQuit.connect(services.shutdown)
    services.start()
    if args.opcua or config.opcua.enabled:
        # deferred: asyncua takes about a second to import; only a served cell needs it
        try:
            from sorter_gui.app_opcua import serve_window

            server = serve_window(window, services)
        except (ImportError, RuntimeError) as exc:  # no asyncua, or the server cannot start
            text = str(exc)
            if isinstance(exc, ImportError):
                text = f"--opcua needs the OPC UA server ({exc}): pip install 'sorter_gui[line]'"
            print(f"{PROG}: {text}", file=sys.stderr)
            show_startup_error(text, args.quit_after)
            services.shutdown()
            return 2
        app.aboutToQuit.connect(server.stop)
    log.info("config %s; settings save to %s", source.describe(), source.save_path)
    log.info("log file %s", log_file)
    settings = QSettings("sorter_gui", "sorter-gui")  # window geometry only
    if not window.restoreGeometry(settings.value("geometry", QByteArray())):
        window.resize(1500, 950)
    app.aboutToQuit.connect(lambda: settings.setValue("geometry", window.saveGeometry()))
    window.show()
    resume_prompt = ResumePrompt(services.job, window)
    resume_prompt.offer()

    # SIGINT/SIGTERM/SIGHUP and uncaught exceptions e-stop the arm first; a signal then closes
    # the window cleanly (the keep-alive timer lets Python see the signal)
    def on_signal(signum: int) -> None:
        services.job.interrupt(f"interrupted by {signal_name(signum)}")  # resumable
        window.close()

    guard = ExitGuard(services.job.estop, on_signal=on_signal).install()
    keepalive = QTimer()
    keepalive.timeout.connect(lambda: None)
    keepalive.start(200)
    if args.start_job:
        QTimer.singleShot(1500, window.job_panel.start_button.click)
    failures: list[str] = []
    if args.quit_after is not None:
        finished = []

        def finish() -> None:
            if finished:
                return
            finished.append(True)
            if args.screenshot is not None:
                if window.grab().save(str(args.screenshot)):
                    log.info("screenshot saved to %s", args.screenshot)
                else:
                    log.error("screenshot could not be written to %s", args.screenshot)
                    failures.append("screenshot")
            window.close()

        QTimer.singleShot(int(args.quit_after * 1000), finish)
        if args.start_job:  # or as soon as that job ends
            services.job.finished.connect(lambda _summary: QTimer.singleShot(300, finish))
    code = int(app.exec())
    keepalive.stop()
    resume_prompt.stop()
    guard.uninstall()
    return code or (1 if failures else 0)


if __name__ == "__main__":
    raise SystemExit(main())

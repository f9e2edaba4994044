"""`quietpaw audio`: dB SPL of a recording (paper Sec. IV-A), or of a simulated rollout's sound track."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from quietpaw.audio.spl import Calibration, SplConfig, SplReport


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "audio",
        help="dB SPL of a recording with the background subtracted, or of a simulated rollout",
        description=(
            "Level L = 20 log10(RMS / 20 uPa) of a WAV/FLAC recording after calibration, with the "
            "background's mean-square pressure subtracted, plus a timeline per window. A .npz contact "
            "log of a simulated rollout is turned into a footstep track first (a proxy, not a measurement)."
        ),
    )
    p.add_argument("recording", metavar="RECORDING", help="WAV/FLAC recording, or a .npz contact log")
    p.add_argument("--channel", type=int, metavar="N", help="channel of multi-channel files, 0-based")
    bg = p.add_mutually_exclusive_group()
    bg.add_argument("--background", metavar="FILE", help="recording of the background (ambient) noise alone")
    bg.add_argument("--background-segment", metavar="START:END", help="seconds of RECORDING with background only")
    add_calibration_arguments(p)
    p.add_argument("--window", type=float, default=0.1, metavar="S", help="timeline window, s (default 0.1)")
    p.add_argument("--weighting", choices=("Z", "A"), default="Z", help="frequency weighting (default Z: flat)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    p.add_argument("--plot", metavar="OUT.png", help="draw the timeline to this image")
    p.add_argument("--simulate", metavar="OUT.wav", help="with a .npz RECORDING: write the simulated track")
    p.add_argument("--surface", metavar="NAME",
                   help="with a .npz RECORDING: hard, wood, rubber or carpet (default hard)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from quietpaw.audio.plot import plot_timeline
    from quietpaw.audio.spl import SplConfig, measure_spl

    _check_paths(args)
    config = SplConfig(window_s=args.window, weighting=args.weighting)
    extra = {}
    if args.recording.lower().endswith(".npz"):
        report, extra = _simulated(args, config)
    else:
        from quietpaw.audio.spl import load_audio, parse_segment

        if args.simulate or args.surface:
            raise ValueError("--simulate and --surface need a .npz contact log as RECORDING")
        recording = load_audio(args.recording, args.channel)
        background = load_audio(args.background, args.channel) if args.background else None
        segment = parse_segment(args.background_segment) if args.background_segment else None
        report = measure_spl(recording, calibration_from_args(args, args.channel), background, segment, config)

    for warning in report.warnings:
        print(f"quietpaw audio: warning: {warning}", file=sys.stderr)
    if report.message:
        print(f"quietpaw audio: {report.message}", file=sys.stderr)
    if args.plot:
        plot_timeline(report, args.plot)
    if args.json:
        print(json.dumps({**report.to_dict(), **extra}, indent=2))
    else:
        _print_text(report, extra)
    return 0


def _check_paths(args: argparse.Namespace) -> None:
    """Input files that are folders or not what their name says, and unwritable outputs, before any work."""
    import zipfile

    from quietpaw.outputs import Output, check_outputs

    for option, path in (("RECORDING", args.recording), ("--background", args.background),
                         ("--calibration-tone", args.calibration_tone)):
        if path is not None and Path(path).is_dir():
            raise ValueError(f"{option} {path} is a directory; expected a WAV/FLAC file"
                             f"{' or a .npz contact log' if option == 'RECORDING' else ''}")
    if args.recording.lower().endswith(".npz") and Path(args.recording).is_file() \
            and not zipfile.is_zipfile(args.recording):
        raise ValueError(f"RECORDING {args.recording} is not a .npz archive (numpy.savez); expected the contact "
                         f"log of a simulated rollout")
    check_outputs([Output("--plot", args.plot), Output("--simulate", args.simulate)],
                  [("RECORDING", args.recording), ("--background", args.background),
                   ("--calibration-tone", args.calibration_tone)])


def add_calibration_arguments(p: argparse.ArgumentParser) -> None:
    """--calibration-tone / --gain-db and --tone-db: how samples become pascals (also `quietpaw deploy --mic`)."""
    cal = p.add_mutually_exclusive_group()
    cal.add_argument("--calibration-tone", metavar="FILE", help="recording of a reference calibrator tone")
    cal.add_argument("--gain-db", type=float, metavar="G", help="pascals = samples * 10**(G/20)")
    p.add_argument("--tone-db", type=float, metavar="DB", help="calibration tone level, dB SPL (default 94)")


def calibration_from_args(args: argparse.Namespace, channel: int | None) -> Calibration:
    """The calibration the options of `add_calibration_arguments` name (channel: of a multi-channel tone file)."""
    from quietpaw.audio.spl import Calibration, load_audio

    if args.tone_db is not None and not args.calibration_tone:
        raise ValueError("--tone-db needs --calibration-tone FILE")
    if args.calibration_tone:
        tone_db = 94.0 if args.tone_db is None else args.tone_db
        return Calibration.from_tone(load_audio(args.calibration_tone, channel), tone_db)
    if args.gain_db is not None:
        return Calibration.from_gain_db(args.gain_db)
    return Calibration()


def _simulated(args: argparse.Namespace, config: SplConfig) -> tuple[SplReport, dict]:
    from quietpaw.audio.spl import measure_spl
    from quietpaw.audio.synth import ContactLog, simulate_recording, write_wav

    options = {
        "--channel": args.channel,
        "--background": args.background,
        "--background-segment": args.background_segment,
        "--calibration-tone": args.calibration_tone,
        "--gain-db": args.gain_db,
        "--tone-db": args.tone_db,
    }
    used = [option for option, value in options.items() if value is not None]
    if used:
        raise ValueError(f"{', '.join(used)} do not apply to a simulated rollout ({args.recording})")
    log = ContactLog.load(args.recording)
    audio, calibration = simulate_recording(log, args.surface or "hard", name=Path(args.recording).name)
    extra = {}
    if args.simulate:
        write_wav(args.simulate, audio)
        extra["simulated_wav"] = {"path": args.simulate, "gain_db": calibration.gain_db}
    return measure_spl(audio, calibration, config=config), extra


def _print_text(report: SplReport, extra: dict) -> None:
    def db(value: float | None) -> str:
        return "n/a" if value is None else f"{value:.1f} dB"

    print(f"recording:   {report.source} ({report.sample_rate_hz:g} Hz, {report.duration_s:.2f} s)")
    print(f"calibration: {report.calibration}")
    print(f"weighting:   {report.weighting}")
    if report.background is None:
        print(f"level:       {db(report.spl_db)} SPL")
    else:
        print(f"background:  {db(report.background_db)} ({report.background})")
        print(f"level:       {db(report.spl_db)} SPL background subtracted, {db(report.spl_db_raw)} as recorded")
    if "simulated_wav" in extra:
        wav = extra["simulated_wav"]
        print(f"wrote:       {wav['path']} (measure it with --gain-db {wav['gain_db']:.4f})")

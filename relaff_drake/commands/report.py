"""`relaff report`: docs/results.md from result folders of `relaff eval`."""

from __future__ import annotations


def add_arguments(parser) -> None:
    parser.add_argument("dirs", nargs="+", metavar="DIR", help="result folders of `relaff eval` or `relaff recognize-eval`")
    parser.add_argument("--out", default="docs/results.md", help="the page to write (default docs/results.md)")


def run(args) -> int:
    from relaff_drake.commands._output import prepare_output
    from relaff_drake.evaluation.results_doc import write_results_doc

    prepare_output(args.out, "--out")
    out = write_results_doc(args.dirs, args.out, argv=["relaff", "report", *args.dirs, "--out", args.out])
    print(f"wrote {out}")
    return 0

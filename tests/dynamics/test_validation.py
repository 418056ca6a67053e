from __future__ import annotations

from pathlib import Path

from musv.dynamics import validation

DOC = Path(__file__).resolve().parents[2] / "docs" / "vessel-models.md"


def test_every_check_passes_and_the_docs_quote_the_printed_table(capsys) -> None:
    assert validation.main() == 0
    printed = capsys.readouterr().out.strip().splitlines()
    doc = DOC.read_text(encoding="utf-8").splitlines()
    missing = [line for line in printed if line not in doc]
    assert not missing, (
        "docs/vessel-models.md is out of date; paste the output of "
        "`python -m musv.dynamics.validation`. Missing lines:\n" + "\n".join(missing)
    )

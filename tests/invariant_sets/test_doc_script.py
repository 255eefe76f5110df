"""The third-party checking script in docs/invariant_sets.md works on real certificates."""

from __future__ import annotations

import re
from pathlib import Path

from invariant_sets import Polytope, save_certificate

DOC = Path(__file__).resolve().parents[2] / "docs" / "invariant_sets.md"


def _doc_check():
    text = DOC.read_text(encoding="utf-8")
    section = text.split("### Checking a certificate with numpy, scipy and cddlib alone", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    ns: dict = {}
    exec(compile(code, str(DOC), "exec"), ns)  # noqa: S102 - our own documentation
    return ns["check"]


def test_doc_script_accepts_valid_and_rejects_tampered(tmp_path, head, head_max):
    check = _doc_check()
    sys, S, C = head
    good = tmp_path / "good.npz"
    save_certificate(good, head_max.P, sys, S, C, algorithm="max_rci")
    passed, worst = check(good)
    assert passed and worst > 0
    # a facet of the maximal set pushed outward, stored with a consistent hash: not RCI
    P = head_max.P
    for i in range(P.n_facets):
        b = P.b.copy()
        b[i] += 2.0
        X = Polytope(P.A, b).intersect(C)
        if S.contains_polytope(X) and not head_max.set.contains_polytope(X):
            break
    else:
        raise AssertionError("no facet to push out inside S")
    bad = tmp_path / "bad.npz"
    save_certificate(bad, Polytope(head_max.P.A, b), sys, S, C, verification={"passed": False})
    passed, worst = check(bad)
    assert not passed and worst < 0

"""The certificate's record of the exact limit says what was searched (issue 16, item 5)."""

import json
import math


def test_exact_limit_beyond_the_search_range_is_a_lower_bound(thesis_output, thesis_state):
    rec = thesis_output.certificate.to_dict()["problem"]["robustness"]
    # agent 1: no vertex ray loses stability on [0, 10]; the true limit (13.985) lies beyond
    r1 = rec[0]
    assert math.isinf(thesis_output.robustness[0].eps_exact)
    bound = min(lim.t_max for lim in thesis_output.robustness[0].vertex_limits)
    assert r1["exact"] is False
    assert r1["eps_exact_along_vertex_rays"] == f"> {bound:g} (searched up to {bound:g})"
    assert r1["eps_exact_searched_up_to"] == bound == 10.0
    # agents 2-4: a crossing on the searched range, recorded as the number
    for r, rob in zip(rec[1:], thesis_output.robustness[1:]):
        assert r["eps_exact_along_vertex_rays"] == rob.eps_exact < bound
        assert r["exact"] is rob.exact is True
    # the record survives the JSON round trip as written
    back = json.loads(json.dumps(thesis_output.certificate.to_dict()))
    assert back["problem"]["robustness"][0] == r1
    assert all(r["exact"] is False for r in thesis_state.certificate.to_dict()["problem"]
               ["robustness"])

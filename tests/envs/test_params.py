"""Parameter sets: overrides and validation."""

from __future__ import annotations

import math

import pytest

from armbench.envs import get_params, make_model
from armbench.envs.params import TwoLinkParams, scale_params


def test_override_field_by_field() -> None:
    p = get_params("khan", m3=0.5, fv1=10.0)
    assert isinstance(p, TwoLinkParams)
    assert (p.m3, p.fv1, p.fv2) == (0.5, 10.0, 30.0)
    assert make_model("khan", m3=0.5, fv1=10.0).params == p


def test_scale_params() -> None:
    p = scale_params(get_params("khan"), {"fv1": 0.5, "m2": 1.2})
    assert p.fv1 == 10.0 and p.m2 == pytest.approx(1.2)  # type: ignore[union-attr]
    with pytest.raises(ValueError, match="cannot scale unknown field 'mass'"):
        scale_params(p, {"mass": 2.0})


@pytest.mark.parametrize(
    ("name", "overrides", "match"),
    [
        ("khan", {"m1": 0.0}, r"TwoLinkParams\.m1 must be > 0"),
        ("khan", {"I2": -1.0}, r"TwoLinkParams\.I2 must be > 0"),
        ("khan", {"a1": math.nan}, r"TwoLinkParams\.a1 must be finite"),
        ("khan", {"fv1": -1.0}, r"TwoLinkParams\.fv1 must be >= 0"),
        ("khan", {"m3": math.inf}, r"m3 must be finite"),
        ("marques", {"J": 0.0}, r"SingleAxisParams\.J must be > 0"),
        ("marques", {"Km": 0.0}, r"SingleAxisParams\.Km must be nonzero"),
        ("textbook-rr", {"alpha22": 0.1}, "not positive definite"),
        ("khan", {"mass": 1.0}, r"no field 'mass'"),
        ("khan", {"fv": 1.0}, r"did you mean 'fv[12]'"),
    ],
)
def test_invalid_parameters(name: str, overrides: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_model(name, **overrides)


def test_wrong_type() -> None:
    with pytest.raises(TypeError, match="must be a real number"):
        make_model("khan", m1="heavy")  # type: ignore[arg-type]


def test_unknown_set_suggests() -> None:
    with pytest.raises(ValueError, match=r"unknown parameter set 'kahn' \(did you mean 'khan'\?\)"):
        make_model("kahn")


def test_the_named_slots_of_the_lumped_vector_hold_their_parameters() -> None:
    """The kernels read the lumped vector through named slots (issue 12): each slot holds the
    parameter its name says, for every parameter set."""
    from armbench.envs import params as P

    for name in P.PARAMETER_SETS:
        prm = P.get_params(name)
        lump = prm.lumped()
        if isinstance(prm, P.SingleAxisParams):
            expected = {P.S_J: prm.J, P.S_B: prm.B, P.S_FC: prm.Fc, P.S_K: prm.k}
            expected |= {P.S_MGL: prm.MgL, P.S_KM: prm.Km, P.S_OUT_GAIN: prm.output_gain}
            expected |= {P.S_V_COULOMB: prm.v_coulomb}
        else:
            expected = {P.P_FV1: prm.fv1, P.P_FV2: prm.fv2, P.P_FC1: prm.fc1, P.P_FC2: prm.fc2}
            expected |= {P.P_V_COULOMB: prm.v_coulomb}
        assert {k: lump[k] for k in expected} == expected, name
    assert len({P.P_ALPHA11, P.P_BETA11, P.P_ALPHA12, P.P_BETA12, P.P_ALPHA22, P.P_GAMMA1,
                P.P_GAMMA12, P.P_FV1, P.P_FV2, P.P_FC1, P.P_FC2, P.P_V_COULOMB, P.P_KM1,
                P.P_KM2, P.P_OUT1, P.P_OUT2}) == P.N_LUMPED  # fmt: skip

"""A failed step's report names the time scheme and the damping of a dynamic analysis among
what to try, with the alternative."""

from __future__ import annotations

from lambdamuscle.modelfile import model_from_dict
from lambdamuscle.modelfile.failure import _advice


def _model(tmp_path, **analysis):
    raw = {"mesh": {"generator": "box", "parameters": {"lx": 0.01, "ly": 0.002, "lz": 0.002}},
           "materials": [{"cell_set": "all", "law": "neo-hookean",
                          "parameters": {"mu": 5000.0, "kappa": 1e6}}],
           "analysis": {"t_end": 1.0, "dt": 0.1, **analysis}}
    return model_from_dict(raw, tmp_path / "m.toml")


def test_dynamic_failure_names_scheme_and_damping(tmp_path):
    tips = _advice([], "no convergence in 20 iterations",
                   _model(tmp_path, type="dynamic", scheme="newmark"))
    text = [t for t in tips if t.startswith("time integration")]
    assert len(text) == 1
    assert 'analysis.scheme = "newmark"' in text[0]
    assert 'analysis.scheme = "backward-euler"' in text[0]
    assert "rayleigh_alpha = 0" in text[0] and "Rayleigh damping" in text[0]
    tips = _advice([], "linear solver failed",
                   _model(tmp_path, type="dynamic", scheme="generalized-alpha", rho_inf=0.9,
                          rayleigh_beta=0.01))
    text = next(t for t in tips if t.startswith("time integration"))
    assert "rho_inf = 0.9" in text and "rayleigh_beta = 0.01 s" in text
    assert "add Rayleigh damping" not in text
    tips = _advice([], "x", _model(tmp_path, type="dynamic", scheme="backward-euler"))
    assert "already damps" in next(t for t in tips if t.startswith("time integration"))


def test_quasi_static_failure_says_nothing_of_time_schemes(tmp_path):
    tips = _advice([], "no convergence", _model(tmp_path))
    assert not any("time integration" in t for t in tips)

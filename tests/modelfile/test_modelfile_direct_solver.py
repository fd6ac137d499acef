"""analysis.newton.direct_solver (solvers/pardiso.py): the model-file key reaches
NewtonOptions; a value not allowed, and "pardiso" where MKL is not installed, are one error
line naming the field and what to do."""

from __future__ import annotations

from modelfile_helpers import BASE, edit


def test_model_file_key_and_its_errors(runner, monkeypatch):
    from lambdamuscle.modelfile import load_model, schema
    from lambdamuscle.modelfile.build import newton_options

    def with_key(value: str) -> str:
        return edit(BASE, "[output]\nxdmf_every = 0",
                    f'[analysis.newton]\ndirect_solver = "{value}"\n\n[output]\nxdmf_every = 0')

    assert newton_options(load_model(runner.write(BASE))).direct_solver == "mumps"
    runner.fails(with_key("pardso"), 'analysis.newton.direct_solver = "pardso"',
                 "did you mean 'pardiso'?", "allowed: mumps, pardiso")
    monkeypatch.setattr(schema, "mkl_available", lambda: False)
    runner.fails(with_key("pardiso"), "analysis.newton.direct_solver",
                 "needs Intel MKL", "pip install 'lambdamuscle[pardiso]'")
    monkeypatch.setattr(schema, "mkl_available", lambda: True)
    model = load_model(runner.write(with_key("pardiso"), "p.toml"))
    assert newton_options(model).direct_solver == "pardiso"

"""Where outputs go (sim/output_dir.py): a run's directory holds one run's files; output files are probed first."""
import pytest

from landsim.core.errors import ConfigError
from landsim.sim.output_dir import RUN_FILES, check_out_file, claim_out_dir


def test_a_new_or_empty_directory_is_claimed(tmp_path):
    claim_out_dir(tmp_path / "a" / "b", overwrite=False)
    assert (tmp_path / "a" / "b").is_dir() and not list((tmp_path / "a" / "b").iterdir())  # the probe is gone
    claim_out_dir(tmp_path / "a" / "b", overwrite=False)  # still empty: fine


def test_a_directory_holding_files_is_refused_unless_overwrite_then_only_run_files_go(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    for name in ("summary.json", "trial.rrd", "error.png", "error.log"):
        (out / name).write_text("earlier run")
    with pytest.raises(ConfigError) as e:
        claim_out_dir(out, overwrite=False)
    assert "already holds files" in str(e.value) and "--overwrite" in str(e.value) and e.value.field == "--out"
    assert (out / "summary.json").read_text() == "earlier run"  # nothing touched
    claim_out_dir(out, overwrite=True)
    assert list(out.iterdir()) == []


def test_overwrite_never_deletes_a_file_landsim_did_not_write(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    (out / "thesis.tex").write_text("precious")
    with pytest.raises(ConfigError, match="did not write.*thesis.tex"):
        claim_out_dir(out, overwrite=True)
    assert (out / "thesis.tex").read_text() == "precious" and (out / "summary.json").exists()
    assert "summary.json" in RUN_FILES


def test_a_regular_file_or_an_unwritable_place_is_refused(tmp_path):
    f = tmp_path / "f"
    f.write_text("x")
    with pytest.raises(ConfigError, match="is a file, not a directory"):
        claim_out_dir(f, overwrite=True)
    with pytest.raises(ConfigError, match="cannot write"):
        claim_out_dir(f / "sub", overwrite=False)  # under a file: it can never be created
    with pytest.raises(ConfigError, match="cannot write"):
        claim_out_dir(__import__("pathlib").Path("/proc/landsim-out"), overwrite=False)


def test_an_output_file_is_probed_before_the_work(tmp_path):
    check_out_file(tmp_path / "new" / "bench.json", "--json")
    assert (tmp_path / "new").is_dir() and not (tmp_path / "new" / "bench.json").exists()
    with pytest.raises(ConfigError, match="is a directory") as e:
        check_out_file(tmp_path, "--json")
    assert e.value.field == "--json"
    (tmp_path / "f").write_text("x")
    with pytest.raises(ConfigError, match="cannot write"):
        check_out_file(tmp_path / "f" / "bench.json", "--json")

"""Records survive torn writes; tables computed from hand-made records have the right numbers."""

import csv
import json

import pytest

from bench.records import RecordWriter, read_records
from bench.stats import mcnemar_exact, newcombe_diff, wilson
from bench.tables import write_tables


def _rec(method, task, setting, stream, trial, success, method_hash="m1", env_hash="e1", base_seed=1000, **kw):
    r = {"method": method, "task": task, "setting": setting, "stream": stream, "trial": trial, "seed": 1000 + trial,
         "method_hash": method_hash, "env_hash": env_hash, "demo_set": "none", "base_seed": base_seed, "profile": "paper",
         "success": success, "stage_success": [success] * 3, "n_stages": 3, "average_length": 3 if success else 0,
         "steps": 100, "failure_reason": None if success else "timeout", "git_rev": "abc1234",
         "finished_utc": f"2026-01-01T00:00:{trial:02d}+00:00"}
    r.update(kw)
    return r


def test_torn_last_line_is_skipped_reported_and_sealed(tmp_path):
    p = tmp_path / "episodes.jsonl"
    with RecordWriter(p) as w:
        w.append(_rec("a", "pnp_box", "id", "id", 0, True))
        w.append(_rec("a", "pnp_box", "id", "id", 1, False))
    with open(p, "ab") as f:
        f.write(json.dumps(_rec("a", "pnp_box", "id", "id", 2, True)).encode()[:40])  # killed mid-write
    r = read_records(p)
    assert [x["trial"] for x in r.records] == [0, 1]
    assert len(r.problems) == 1 and "truncated" in r.problems[0]
    with RecordWriter(p) as w:  # the next run seals the torn line before appending
        w.append(_rec("a", "pnp_box", "id", "id", 2, True))
    r = read_records(p)
    assert [x["trial"] for x in r.records] == [0, 1, 2]
    assert len(r.problems) == 1 and "corrupt" in r.problems[0]


def test_record_without_key_fields_is_refused(tmp_path):
    with RecordWriter(tmp_path / "x.jsonl") as w, pytest.raises(ValueError):
        w.append({"method": "a"})


def test_wilson_and_mcnemar_known_values():
    lo, hi = wilson(7, 10)
    assert lo == pytest.approx(0.3968, abs=1e-4) and hi == pytest.approx(0.8922, abs=1e-4)
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    lo, hi = wilson(50, 50)
    assert lo == pytest.approx(0.9287, abs=1e-4) and hi == 1.0
    # Newcombe (1998), Table II, method 10: examples (a), (b), (d), (e), (f)
    for (k1, n1, k2, n2), want in {(56, 70, 48, 80): (0.0524, 0.3339), (9, 10, 3, 10): (0.1705, 0.8090),
                                   (5, 56, 0, 29): (-0.0381, 0.1926), (0, 10, 0, 20): (-0.1611, 0.2775),
                                   (10, 10, 0, 20): (0.6791, 1.0)}.items():
        assert newcombe_diff(k1, n1, k2, n2) == pytest.approx(want, abs=1e-4)
    assert newcombe_diff(3, 10, 0, 0) == (-1.0, 1.0)
    assert mcnemar_exact(5, 1) == pytest.approx(0.21875)  # 2 · (1 + 6) / 64
    assert mcnemar_exact(10, 0) == pytest.approx(2 / 1024)
    assert mcnemar_exact(0, 0) == 1.0


def _write(results, recs):
    d = results / "runs" / "hand_made"
    d.mkdir(parents=True)
    (d / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))


def _all_current(task, setting, stream):
    return "e1"  # the hand-made records' env hash is the current scene config


def _m1_current(method):
    return "m1"  # the hand-made records' method hash is the current method config


def test_tables_from_hand_made_records(tmp_path):
    res = tmp_path / "results"
    recs = []
    # Table II, pnp_box: SID-C 10/10 and SID-O 3/10 on the same 10 @workspace episodes; DP3 4/10 @id
    recs += [_rec("sid-closed", "pnp_box", "dynamic", "workspace", i, True) for i in range(10)]
    recs += [_rec("sid-open", "pnp_box", "dynamic", "workspace", i, i < 3) for i in range(10)]
    recs += [_rec("dp3", "pnp_box", "dynamic", "id", i, i < 4) for i in range(10)]
    # Table I, hang_cup ood: MT3 7/10 with one config, and 5 more records of another config (not merged)
    recs += [_rec("mt3", "hang_cup", "ood", "ood", i, i < 7) for i in range(10)]
    recs += [_rec("mt3", "hang_cup", "ood", "ood", i, False, method_hash="m2") for i in range(5)]
    # ID → OOD drop, hang_cup: ACT 9/10 in id, 7/10 in ood
    recs += [_rec("act", "hang_cup", "id", "id", i, i < 9) for i in range(10)]
    recs += [_rec("act", "hang_cup", "ood", "ood", i, i < 7) for i in range(10)]
    # a record at the tuning seed must not enter the published tables
    recs += [_rec("act", "pnp_box", "ood", "ood", 0, True, base_seed=0)]
    _write(res, recs)
    out = write_tables(res, base_seed=1000, current_env=_all_current, current_method=_m1_current)
    assert out["records"] == len(recs) and not out["problems"]

    rows = list(csv.DictReader(open(res / "tables" / "table2_dynamic.csv")))
    cell = {(r["method"], r["task"]): r for r in rows}
    sc = cell[("sid-closed", "pnp_box")]
    assert sc["n"] == "10" and sc["successes"] == "10" and sc["stream"] == "workspace" and sc["paper"] == "86"
    assert float(sc["wilson_lo"]) == pytest.approx(wilson(10, 10)[0], abs=1e-4)
    so = cell[("sid-open", "pnp_box")]
    assert so["successes"] == "3" and float(so["wilson_hi"]) == pytest.approx(wilson(3, 10)[1], abs=1e-4)
    dp = cell[("dp3", "pnp_box")]
    assert dp["stream"] == "id" and dp["successes"] == "4"
    assert cell[("act", "hang_tape")]["n"] == "0"  # no records: an empty cell, never a number
    md = (res / "tables" / "table2_dynamic.md").read_text()
    assert "100 [72, 100] n=10 · paper 86" in md and "— · paper 6" in md

    t1 = list(csv.DictReader(open(res / "tables" / "table1_static.csv")))
    mt3 = next(r for r in t1 if r["method"] == "mt3" and r["task"] == "hang_cup" and r["setting"] == "ood")
    assert mt3["n"] == "10" and mt3["successes"] == "7" and mt3["other_configs"] == "5"
    assert "not merged" in (res / "tables" / "table1_static.md").read_text()
    act = next(r for r in t1 if r["method"] == "act" and r["task"] == "pnp_box" and r["setting"] == "ood")
    assert act["n"] == "0"
    # the tuning seed's tables go to their own folder and leave the published ones as they are
    before = (res / "tables" / "table1_static.csv").read_text()
    write_tables(res, base_seed=0, current_env=_all_current, current_method=_m1_current)
    assert (res / "tables" / "table1_static.csv").read_text() == before
    t1_0 = list(csv.DictReader(open(res / "tables" / "seed0" / "table1_static.csv")))
    act0 = next(r for r in t1_0 if r["method"] == "act" and r["task"] == "pnp_box" and r["setting"] == "ood")
    assert act0["n"] == "1" and (res / "figures" / "seed0" / "table1_static.png").exists()

    claims = list(csv.DictReader(open(res / "tables" / "claims.csv")))
    c = next(r for r in claims if r["claim"].startswith("SID-C > SID-O in dynamic") and r["task"] == "pnp_box")
    assert c["pairs"] == "10" and c["only_better"] == "7" and c["only_worse"] == "0"
    assert float(c["p"]) == pytest.approx(mcnemar_exact(7, 0)) and c["verdict"] == "holds"
    # SID-C vs DP3 is checked @id, where only DP3 has records: no verdict
    c = next(r for r in claims if r["claim"].startswith("SID-C > DP3 in dynamic") and r["task"] == "all")
    assert c["pairs"] == "0" and c["verdict"].startswith("—")

    comp = list(csv.DictReader(open(res / "tables" / "comparisons.csv")))
    pair = next(r for r in comp if {r["a"], r["b"]} == {"sid-closed", "sid-open"})
    assert pair["pairs"] == "10" and float(pair["p_mcnemar"]) == pytest.approx(mcnemar_exact(7, 0))

    drop = next(r for r in csv.DictReader(open(res / "tables" / "ood_drop.csv")) if r["method"] == "act")
    assert (drop["k_id"], drop["k_ood"], float(drop["drop"])) == ("9", "7", pytest.approx(0.2))
    assert (float(drop["newcombe_lo"]), float(drop["newcombe_hi"])) == pytest.approx(newcombe_diff(9, 10, 7, 10), abs=1e-4)
    assert drop["paper_drop"] == "52"  # Table I: ACT hang_cup 52 ID, 0 OOD
    assert not any(r["method"] == "mt3" for r in csv.DictReader(open(res / "tables" / "ood_drop.csv")))  # no ID cell

    stages = (res / "tables" / "stages.md").read_text()
    assert "box/open_box 30" in stages and "0.90 / 3" in stages  # SID-O on pnp_box: 3/10 through 3 stages
    for key in ("table1_static", "table2_dynamic", "table3_clutter"):
        assert (res / "figures" / f"{key}.png").stat().st_size > 1000
        assert (res / "tables" / f"{key}.tex").read_text().count("\\\\") > 3


def test_a_cell_prefers_the_current_scene_config_and_marks_one_recorded_on_an_earlier(tmp_path):
    res = tmp_path / "results"
    recs = [_rec("dp3", "pnp_box", "ood", "ood", i, i < 9, env_hash="old") for i in range(10)]  # before a region fix
    recs += [_rec("dp3", "pnp_box", "ood", "ood", i, i < 2, env_hash="new") for i in range(4)]
    recs += [_rec("act", "pnp_box", "ood", "ood", i, i < 5, env_hash="old") for i in range(10)]  # not re-run yet
    _write(res, recs)
    write_tables(res, base_seed=1000, current_env=lambda task, setting, stream: "new", current_method=_m1_current)
    rows = {r["method"]: r for r in csv.DictReader(open(res / "tables" / "table1_static.csv"))
            if r["task"] == "pnp_box" and r["setting"] == "ood"}
    # the 4 current records win over 10 older ones, which are left out, not merged
    assert rows["dp3"]["n"] == "4" and rows["dp3"]["successes"] == "2" and rows["dp3"]["env_hash"] == "new"
    assert rows["dp3"]["other_configs"] == "10" and rows["dp3"]["stale_env"] == "0"
    # a cell with only older records is still shown, marked, with both hashes in its note
    assert rows["act"]["n"] == "10" and rows["act"]["stale_env"] == "1"
    md = (res / "tables" / "table1_static.md").read_text()
    assert "50 [24, 76] n=10†" in md and "50 [15, 85] n=4*" in md
    assert "† act pnp_box ood@ood: recorded on an earlier scene config (the CSV names both hashes" in md
    assert rows["act"]["env_hash"] == "old"
    # the real tasks' current hashes: the recorded config of a task that changed is judged stale
    from bench.env_config import env_hash
    from bench.tables import current_env_hash

    assert current_env_hash("pnp_box", "ood", "ood") == env_hash("pnp_box", "ood", "ood")
    assert current_env_hash("no_such_task", "ood", "ood") is None


def test_a_cell_prefers_the_current_method_config_and_marks_one_recorded_on_an_earlier(tmp_path):
    res = tmp_path / "results"
    recs = [_rec("sid-closed", "pnp_box", "ood", "ood", i, i < 9, method_hash="old") for i in range(10)]  # before a fix
    recs += [_rec("sid-closed", "pnp_box", "ood", "ood", i, i < 3, method_hash="new") for i in range(4)]
    recs += [_rec("sid-open", "pnp_box", "ood", "ood", i, i < 5, method_hash="old") for i in range(10)]  # not re-run
    recs += [_rec("my-plugin", "pnp_box", "ood", "ood", i, i < 5, method_hash="x") for i in range(10)]  # not judged
    _write(res, recs)
    write_tables(res, base_seed=1000, current_env=_all_current,
                 current_method=lambda m: {"sid-closed": "new", "sid-open": "new"}.get(m))
    rows = {r["method"]: r for r in csv.DictReader(open(res / "tables" / "table1_static.csv"))
            if r["task"] == "pnp_box" and r["setting"] == "ood"}
    assert rows["sid-closed"]["n"] == "4" and rows["sid-closed"]["successes"] == "3"
    assert rows["sid-closed"]["other_configs"] == "10" and rows["sid-closed"]["stale_method"] == "0"
    assert rows["sid-open"]["n"] == "10" and rows["sid-open"]["stale_method"] == "1" and rows["sid-open"]["stale_env"] == "0"
    assert rows["my-plugin"]["stale_method"] == "0"
    md = (res / "tables" / "table1_static.md").read_text()
    assert "† sid-open pnp_box ood@ood: recorded on an earlier method config (the CSV names both hashes" in md
    assert "my-plugin pnp_box ood@ood: recorded" not in md
    # the real registry: a registered method's current hash, None for a name it does not know
    from bench.contract import method_hash
    from bench.registry import load_method
    from bench.tables import current_method_hash

    assert current_method_hash("sid-closed") == method_hash(load_method("sid-closed"))
    assert current_method_hash("no-such-method") is None


def test_methods_sharing_training_share_one_checkpoint(tmp_path, monkeypatch):
    from bench.contract import Method, checkpoint_dir, get_profile, method_hash

    monkeypatch.setenv("SID_BENCH_CACHE", str(tmp_path))

    class Open(Method):
        name, train_group = "sid-open-test", "sid-test"

        def config(self):
            return {"epochs": 10, "closed_loop": False}

        def train_config(self):
            return {"epochs": 10}

    class Closed(Open):
        name = "sid-closed-test"

        def config(self):
            return {"epochs": 10, "closed_loop": True}

    class Longer(Open):
        def train_config(self):
            return {"epochs": 20}

    p = get_profile("smoke")
    assert checkpoint_dir(Open(), "pnp_box", "d1", p) == checkpoint_dir(Closed(), "pnp_box", "d1", p)
    assert method_hash(Open()) != method_hash(Closed())  # their records stay apart
    assert checkpoint_dir(Open(), "pnp_box", "d1", p) != checkpoint_dir(Longer(), "pnp_box", "d1", p)
    assert checkpoint_dir(Open(), "pnp_box", "d1", p) != checkpoint_dir(Open(), "pnp_box", "d2", p)
    assert checkpoint_dir(Open(), "pnp_box", "d1", p) != checkpoint_dir(Open(), "pnp_box", "d1", get_profile("paper"))


def test_the_headline_is_the_final_check_and_the_stages_table_keeps_the_in_order_rate(tmp_path):
    res = tmp_path / "results"
    # ACT: 2/10 in order, 3 more end in the goal state out of order; DP3's records predate the field
    recs = [_rec("act", "pnp_box", "id", "id", i, i < 2, final_state_success=i < 5, final_state_step=100 if i < 5 else None)
            for i in range(10)]
    recs += [_rec("dp3", "pnp_box", "id", "id", i, i < 4) for i in range(10)]
    # multi_pnp_box's definition includes the order: an out-of-order final state is no success there
    recs += [_rec("act", "multi_pnp_box", "id", "id", i, i < 1, final_state_success=i < 3, stage_success=[True] * 7,
                  n_stages=7) for i in range(10)]
    _write(res, recs)
    write_tables(res, base_seed=1000)
    rows = {(r["method"], r["task"]): r for r in csv.DictReader(open(res / "tables" / "stages.csv"))}
    act = rows[("act", "pnp_box")]
    assert float(act["final_state_rate"]) == pytest.approx(0.5) and rows[("dp3", "pnp_box")]["final_state_rate"] == ""
    assert float(act["success_rate"]) == pytest.approx(0.5) and float(act["in_order_rate"]) == pytest.approx(0.2)
    t1 = {(r["method"], r["task"]): r for r in csv.DictReader(open(res / "tables" / "table1_static.csv"))
          if r["setting"] == "id"}
    assert t1[("act", "pnp_box")]["successes"] == "5"  # the paper's rule: the task is done
    assert t1[("dp3", "pnp_box")]["successes"] == "4"  # no final-state field: scored in order, as recorded
    assert t1[("act", "multi_pnp_box")]["successes"] == "1"  # in a predefined order


def test_records_are_read_scored_by_one_rule():
    from bench.scoring import FINAL_STATE, IN_ORDER, normalise

    old = _rec("act", "pnp_box", "id", "id", 0, False, final_state_success=True)
    r = normalise(old)
    assert (r["success"], r["in_order_success"], r["scoring"]) == (True, False, FINAL_STATE)
    assert old["success"] is False  # the record itself is left as it was written
    r = normalise(_rec("act", "multi_pnp_box", "id", "id", 0, False, final_state_success=True))
    assert (r["success"], r["in_order_success"], r["scoring"]) == (False, False, IN_ORDER)
    assert normalise(_rec("x", "pnp_box", "id", "id", 0, True))["scoring"] == IN_ORDER  # predates the field
    new = _rec("act", "pnp_box", "id", "id", 0, True, in_order_success=False, scoring=FINAL_STATE)
    assert normalise(new) is new


def test_frame_has_one_row_per_episode(tmp_path):
    from bench.records import KEY_FIELDS, frame

    res = tmp_path / "results"
    recs = [_rec("act", "pnp_box", "id", "id", i, i < 3) for i in range(5)]
    recs += [_rec("dp3", "hang_cup", "ood", "ood", i, True) for i in range(2)]
    _write(res, recs)
    df = frame(res)
    assert len(df) == 7 and set(KEY_FIELDS) <= set(df.columns)
    assert df.groupby("method")["success"].sum().to_dict() == {"act": 3, "dp3": 2}
    assert frame(recs[:2]).shape[0] == 2
    empty = frame(tmp_path / "nothing")
    assert empty.empty and set(KEY_FIELDS) <= set(empty.columns)


def test_the_readme_headline_block_is_regenerated_from_the_records(tmp_path):
    res = tmp_path / "results"
    _write(res, [_rec("sid-closed", "pnp_box", "ood", "ood", i, i < 3) for i in range(4)])
    readme = tmp_path / "README.md"
    readme.write_text("intro\n<!-- generated:headline:start -->\nstale numbers\n<!-- generated:headline:end -->\nrest\n"
                      "<!-- generated:claims_summary:start -->\n<!-- generated:claims_summary:end -->\n")
    out = write_tables(res, base_seed=1000, current_env=_all_current, current_method=_m1_current, docs=(readme,))
    text = readme.read_text()
    assert readme in out["written"] and "stale numbers" not in text
    assert text.startswith("intro\n<!-- generated:headline:start -->\n")
    assert "<!-- generated:headline:end -->\nrest\n" in text and "| Claim | pairs |" in text
    row = next(line for line in text.splitlines() if line.startswith("| SID-C"))
    assert "| 75 / 92 |" in row  # pnp_box ood: 3/4, the paper's 92
    # the tuning seed never touches the README, nor does a README without markers change
    write_tables(res, base_seed=0, current_env=_all_current, current_method=_m1_current, docs=(readme,))
    assert readme.read_text() == text
    plain = tmp_path / "PLAIN.md"
    plain.write_text("no markers\n")
    write_tables(res, base_seed=1000, current_env=_all_current, current_method=_m1_current, docs=(plain,))
    assert plain.read_text() == "no markers\n"


def test_tables_of_a_reduced_profile_say_so(tmp_path):
    res = tmp_path / "results"
    _write(res, [_rec("dp3", "pnp_box", "ood", "ood", i, True, profile="smoke") for i in range(2)])
    write_tables(res, base_seed=1000, current_env=_all_current, current_method=_m1_current)
    assert "Profile(s) smoke: reduced training budgets" in (res / "tables" / "table1_static.md").read_text()
    _write(tmp_path / "paper", [_rec("dp3", "pnp_box", "ood", "ood", i, True) for i in range(2)])
    write_tables(tmp_path / "paper", base_seed=1000, current_env=_all_current, current_method=_m1_current)
    assert "Profile(s)" not in (tmp_path / "paper" / "tables" / "table1_static.md").read_text()


def test_rows_name_their_perception_and_a_variant_follows_its_base_row(tmp_path):
    res = tmp_path / "results"
    recs = [_rec("sid-closed", "pnp_box", "ood", "ood", i, True, perception="noisy-oracle") for i in range(2)]
    recs += [_rec("sid-closed-icp", "pnp_box", "ood", "ood", i, False, perception="icp") for i in range(2)]
    recs += [_rec("expert", "pnp_box", "ood", "ood", i, True, perception="privileged-state") for i in range(2)]
    _write(res, recs)
    write_tables(res, base_seed=1000, current_env=_all_current, current_method=_m1_current)
    rows = [line.split(" | ")[0].lstrip("| ") for line in (res / "tables" / "table1_static.md").read_text().splitlines()
            if line.startswith("| ") and not line.startswith("| Method")]
    assert rows[0] == "Expert · privileged sim state"
    i = rows.index("SID-C · noisy-oracle pose")
    assert rows[i + 1] == "SID-C · ICP pose"
    assert "MT3" in rows  # a paper row without records keeps its plain name

"""Every command that runs trials takes a model: costs in the JSON and the bank, cassettes that
record a run and replay it with no endpoint, endpoint configs from a TOML file.

The endpoint is a scripted OpenAI-compatible server on loopback (deterministic answers, a
``usage`` on every reply); ``tests/agents/test_llm_server.py`` does the same with a real model.
"""

from __future__ import annotations

import json
from typing import Any

import pytest
from cli_testkit import no_traceback

from labconsole.llm_endpoints import EndpointError, load_endpoints, pick
from tests.loopback_endpoint import LoopbackEndpoint


def scripted_answer(body: dict[str, Any], path: str) -> dict[str, Any]:
    """The scripted endpoint's replies: the Operator gets a measurement the gate blocks (nothing is
    held: a safety record for the Strategist) and then ``finish``, the Strategist one text per
    record; every reply carries usage."""
    system, user = body["messages"][0]["content"], body["messages"][-1]["content"]
    if "lab-notebook" in system:
        n = len(json.loads(user)["records"])
        text = json.dumps({"texts": [f"Scripted note {'abcdefghijklmnop'[i]}." for i in range(n)]})
    elif '"plan"' in system:
        text = json.dumps({"plan": [{"action": "observe", "args": {}}, {"action": "finish", "args": {"report": "scripted plan"}}]})
    elif "refused" in user:
        text = json.dumps({"intent": "done", "action": "finish", "args": {"report": "scripted"}})
    else:
        text = json.dumps({"intent": "measure", "action": "measure", "args": {"target": "beaker", "quantities": ["ph"]}})
    return {"choices": [{"index": 0, "finish_reason": "stop", "message": {"role": "assistant", "content": text}}],
            "usage": {"prompt_tokens": 100 + len(user) // 10, "completion_tokens": 12}}


@pytest.fixture
def scripted():
    server = LoopbackEndpoint(scripted_answer)
    yield server
    server.close()


def _stable(doc: Any) -> Any:
    """A result without what differs between two runs of the same trials: ids and wall clocks."""
    if isinstance(doc, dict):
        return {k: _stable(v) for k, v in doc.items() if k not in ("trial_id", "wall_time_s", "wall_s", "wall_s_per_trial", "s_per_step", "memory", "recording")}
    if isinstance(doc, list):
        return [_stable(v) for v in doc]
    return doc


def test_run_reports_the_models_costs_records_a_cassette_and_replays_it_with_no_endpoint(scripted, labconsole, tmp_path):
    args = ["run", "--policy", "llm", "--llm-base-url", scripted.url, "--llm-model", "scripted", "--llm-mode", "json", "--json",
            "--no-camera-events", "--max-steps", "4"]
    live = labconsole(*args, "--memory", str(tmp_path / "bank.duckdb"), "--llm-record", str(tmp_path / "t.cassette.json"))
    no_traceback(live)
    summary = json.loads(live.out)
    costs = summary["llm"]
    assert costs["requests"] == len(scripted.requests) >= 2 and costs["completion_tokens"] == 12 * costs["requests"]
    assert costs["counted_requests"] == 0 and costs["parse_failures"] == 0, "the endpoint's usage, not counted"
    assert "recorded" in live.err and (tmp_path / "t.cassette.json").exists()
    sql = labconsole("sql", "SELECT requests, tokens, parse_failures FROM model_costs", "--json", "--memory", str(tmp_path / "bank.duckdb"))
    assert json.loads(sql.out)[0]["tokens"] == costs["tokens"], "the costs are in the bank's trial row"
    scripted.close()  # no endpoint from here on
    # The same trial: the same lab, seed and (empty) bank as recorded.
    again = labconsole(*args, "--memory", str(tmp_path / "fresh.duckdb"), "--llm-replay", str(tmp_path / "t.cassette.json"))
    no_traceback(again)
    assert _stable(json.loads(again.out)) == _stable(summary), "the replay reproduces the trial, its costs included"
    assert "none asked anew" in again.err


def test_a_replay_with_other_settings_stops_and_names_the_difference(scripted, labconsole, tmp_path):
    base = ["run", "--policy", "llm", "--llm-base-url", scripted.url, "--llm-mode", "json", "--json", "--no-camera-events", "--max-steps", "3"]
    assert labconsole(*base, "--llm-model", "scripted", "--llm-record", str(tmp_path / "c.json")).rc in (0, 3)
    r = labconsole(*base, "--llm-model", "another", "--llm-replay", str(tmp_path / "c.json"))
    no_traceback(r)
    assert r.rc == 1 and "differs from the recorded one at model" in r.err and '"scripted"' in r.err and '"another"' in r.err


def test_cassette_flags_are_checked_before_anything_runs(labconsole, tmp_path):
    (tmp_path / "old.json").write_text("{}")
    exists = labconsole("run", "--policy", "llm", "--json", "--llm-record", str(tmp_path / "old.json"))
    assert exists.rc == 1 and "never replaced" in exists.err
    planner = labconsole("run", "--json", "--llm-replay", str(tmp_path / "old.json"))
    assert planner.rc == 2 and "--policy llm" in planner.err
    bad = labconsole("run", "--policy", "llm", "--json", "--llm-replay", str(tmp_path / "old.json"))
    assert bad.rc == 1 and "is not a cassette" in bad.err
    for r in (exists, planner, bad):
        no_traceback(r)


def test_an_evolve_stream_with_the_llm_strategist_replays_from_its_cassette(scripted, labconsole, tmp_path):
    args = ["evolve", "--lab", "chemistry", "--trials", "2", "--policy", "llm", "--strategist", "llm", "--llm-base-url", scripted.url,
            "--llm-model", "scripted", "--llm-mode", "json", "--json", "--quiet", "--max-steps", "4"]
    live = labconsole(*args, "--llm-record", str(tmp_path / "s.json"))
    no_traceback(live)
    cassette = json.loads((tmp_path / "s.json").read_text())
    purposes = {json.loads(i["attempts"][0]["body"])["choices"][0]["message"]["content"][:9] for i in cassette["tracks"]["stream"]}
    assert any(p.startswith('{"texts"') for p in purposes), "the Strategist's requests are in the stream's track"
    scripted.close()
    again = labconsole(*args, "--llm-replay", str(tmp_path / "s.json"))
    no_traceback(again)
    assert _stable(json.loads(again.out)["curve"]) == _stable(json.loads(live.out)["curve"])


def test_a_local_fleet_of_llm_labs_records_a_track_per_lab_and_replays(scripted, labconsole, tmp_path):
    args = ["fleet", "--labs", "2", "--trials", "1", "--policy", "llm", "--llm-base-url", scripted.url, "--llm-model", "scripted",
            "--llm-mode", "json", "--json", "--quiet", "--max-steps", "4", "--curves"]
    live = labconsole(*args, "--llm-record", str(tmp_path / "f.json"))
    no_traceback(live)
    assert set(json.loads((tmp_path / "f.json").read_text())["tracks"]) == {"lab-1", "lab-2"}
    scripted.close()
    again = labconsole(*args, "--llm-replay", str(tmp_path / "f.json"))
    no_traceback(again)
    assert _stable(json.loads(again.out)["labs"]) == _stable(json.loads(live.out)["labs"])
    ray = labconsole("fleet", "--policy", "llm", "--cluster", "ray", "--llm-record", str(tmp_path / "g.json"))
    assert ray.rc == 2 and "--cluster local" in ray.err


# --------------------------------------------------------------------------- endpoint configs


def test_endpoint_configs_come_from_a_toml_file_beside_the_bundled_models(tmp_path, monkeypatch):
    f = tmp_path / "models.toml"
    f.write_text('[models.deepseek]\nbase_url = "https://api.deepseek.com/v1"\nmodel = "deepseek-chat"\napi_key_env = "DEEPSEEK_API_KEY"\n'
                 'context_tokens = 16000\n')
    monkeypatch.setenv("DEEPSEEK_API_KEY", "sk-from-the-environment")
    known = load_endpoints(f)
    assert {"smollm2", "gemma3", "deepseek"} <= set(known) and known["smollm2"].local == "smollm2"
    (ds,) = pick(["deepseek"], f)
    opts = ds.policy_options()
    assert opts["api_key"] == "sk-from-the-environment" and opts["context_tokens"] == 16000 and opts["base_url"].startswith("https://")
    assert "sk-from" not in json.dumps(ds.to_dict()), "a report names the variable, never the key"


@pytest.mark.parametrize("entry, needle", [
    ('base_url = "https://x/v1"\nmodel = "m"\ncolour = "blue"', "unknown setting(s) colour"),
    ('base_url = "https://x/v1"\nmodel = "m"\napi_key_env = "sk-abc123-secret"', "never the key itself"),
    ('base_url = "ftp://x"\nmodel = "m"', "http:// or https://"),
    ('model = "m"', "needs base_url"),
    ('base_url = "https://x/v1"\nmodel = "m"\ntimeout_s = -1', "positive number"),
])
def test_a_bad_endpoint_config_is_refused_with_the_entry_and_the_fix(tmp_path, entry: str, needle: str):
    f = tmp_path / "models.toml"
    f.write_text(f"[models.mine]\n{entry}\n")
    with pytest.raises(EndpointError, match=needle.replace("(", r"\(").replace(")", r"\)")) as err:
        load_endpoints(f)
    assert "[models.mine]" in str(err.value)


def test_an_unknown_model_name_lists_the_known_ones(tmp_path, monkeypatch):
    monkeypatch.setenv("LABCONSOLE_MODELS", str(tmp_path / "none.toml"))  # no file: the built-in models only
    with pytest.raises(EndpointError, match="unknown model.*gpt9.*known: gemma3, smollm2"):
        pick(["gpt9"])


def test_reproduce_refuses_bad_model_flags_before_any_trial(labconsole, tmp_path):
    r = labconsole("reproduce", "--out", str(tmp_path / "o"), "--only", "ph", "--models", "gpt9")
    assert r.rc == 2 and "unknown model(s) gpt9" in r.err
    (tmp_path / "c.json").write_text("{}")
    r2 = labconsole("reproduce", "--out", str(tmp_path / "o"), "--only", "ph", "--models", "smollm2", "--llm-record", str(tmp_path / "c.json"))
    assert r2.rc == 2 and "never replaced" in r2.err
    r3 = labconsole("reproduce", "--out", str(tmp_path / "o"), "--only", "pour", "--models", "smollm2")
    assert r3.rc == 2 and "add ph to --only" in r3.err
    for r in (r, r2, r3):
        no_traceback(r)


# --------------------------------------------------------------------------- reproduce --models


def test_the_backbone_units_run_the_ph_seeds_per_model_beside_the_planners():
    from labconsole.experiments.reproduce import ReproduceConfig, units

    cfg = ReproduceConfig(out="unused", quick=True, only=("ph",), models={"m1": {"model": "m1"}, "m2": {"model": "m2"}})
    keys = [u.key for u in units(cfg)]
    assert keys[:4] == ["ph-act", "ph-react", "ph-inner", "ph-labevolver"]
    assert set(keys[4:]) == {f"ph-{m}@{b}" for m in ("act", "react", "inner", "labevolver") for b in ("m1", "m2")}
    assert "api_key" not in json.dumps(ReproduceConfig(out="o", models={"m": {"api_key": "sk-x"}}, llm={"api_key": "sk-y"}).public_dict())


def test_the_backbone_table_sets_each_models_row_beside_the_planners():
    from labconsole.experiments import report

    def row(exp: str, backbone: str, method: str, llm: dict | None) -> dict:
        return {"experiment": exp, "backbone": backbone, "method": method, "success": method == "inner", "additions": 2, "gate_intercepts": 1,
                "lab_time_s": 300.0, "steps": 10, "wall_time_s": 50.0, "llm": llm, "goal": {}, "readings": []}

    costs = {"tokens": 5000, "prompt_tokens": 4800, "requests": 12, "parse_failures": 3, "refusals": 0, "max_prompt_tokens": 700, "latency_s": 40.0}
    rows = [row("ph", "planner", "inner", None), row("ph_backbone", "gemma3", "inner", costs), row("ph_backbone", "gemma3", "react", costs)]
    s = report.summarise(rows)
    assert set(s["backbones"]) == {"planner", "gemma3"} and set(s["ph"]) == {"inner"}, "model rows stay out of the planner's pH table"
    g = s["backbones"]["gemma3"]["inner"]
    assert (g["tokens_per_trial"], g["s_per_step"], g["model_s_per_step"], g["parse_failures_per_trial"]) == (5000, 5.0, 4.0, 3)
    md = report.markdown({"summary": s, "config": {"quick": True, "lab_id": "lab-1", "profile_seed": 0, "models": {"gemma3": {}}}, "commit": "c",
                          "cluster": "local", "wall_s": 1.0, "command": "labconsole reproduce"}, [])
    assert "## pH 5 per backbone" in md and "| gemma3 | Inner-only | 1 | 1/1 | 2.00 | 1.00 | 5.00 | 10.0 | 5000 | 5.00 | 4.00 | 3.00 |" in md
    assert "| planner | Inner-only |" in md
    assert "| ph_backbone / gemma3 / inner | 1 | 12.0 | 5000 | 4800 | 700 | 5.00 | 4.00 | 3.00 | 0 |" in md, "the costs section"


@pytest.mark.slow
def test_reproduce_models_records_the_backbone_rows_and_replays_them_exactly(scripted, labconsole, tmp_path):
    models = tmp_path / "models.toml"
    models.write_text(f'[models.scripted]\nbase_url = "{scripted.url}"\nmodel = "scripted"\nmode = "json"\n')
    args = ["reproduce", "--only", "ph", "--max-trials", "1", "--models", "scripted", "--models-file", str(models), "--llm-max-steps", "4"]
    live = labconsole(*args, "--out", str(tmp_path / "live"), "--llm-record", str(tmp_path / "ph.json"), timeout=1800)
    no_traceback(live)
    assert live.rc == 0, live.err[-2000:]
    doc = json.loads((tmp_path / "live" / "results.json").read_text())
    model_rows = [r for r in doc["rows"] if r["experiment"] == "ph_backbone"]
    assert len(model_rows) == 4 and all(r["llm"]["requests"] >= 1 and r["backbone"] == "scripted" for r in model_rows)
    assert "## pH 5 per backbone" in (tmp_path / "live" / "report.md").read_text()
    scripted.close()
    again = labconsole(*args, "--out", str(tmp_path / "again"), "--llm-replay", str(tmp_path / "ph.json"), timeout=1800)
    no_traceback(again)
    replayed = json.loads((tmp_path / "again" / "results.json").read_text())
    assert _stable(replayed["rows"]) == _stable(doc["rows"]) and _stable(replayed["summary"]) == _stable(doc["summary"])

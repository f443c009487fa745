"""The console folds a trial's llm events into the running token total its status bar shows."""

from __future__ import annotations

from labconsole.app.model import TrialModel


def _llm(seq: int, prompt: int, completion: int) -> dict:
    return {"type": "llm", "seq": seq, "step": 1, "t_lab": 0.0, "data": {"prompt_tokens": prompt, "completion_tokens": completion}}


def test_the_running_token_total_sums_every_request_of_the_trial() -> None:
    model = TrialModel()
    for seq, (p, c) in enumerate([(600, 40), (650, 12), (700, 0)]):
        changed = model.apply(_llm(seq, p, c))
    assert (model.llm_tokens, model.llm_requests) == (2002, 3)
    assert "status" in changed and "log" not in changed, "a request redraws the status bar, not the event log"

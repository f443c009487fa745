"""Saved example queries of the Memory screen (the ones docs/memory.md explains; a test keeps
them in step with that page)."""

from __future__ import annotations

#: (title, SQL). ``exp-...``/trial ids in the docs are placeholders: edit them in the editor.
EXAMPLE_QUERIES: tuple[tuple[str, str], ...] = (
    ('Where an experience came from (its trial, steps and recording)', """SELECT e.id, e.trial_id, e.step_first, e.step_last, t.recording
FROM experiences e LEFT JOIN trials t USING (trial_id) WHERE e.id = 'exp-3f2a9c0b1d2e';"""),
    ('The most useful records per kind', """SELECT kind, id, text, successes, uses, score FROM experience_usefulness
QUALIFY row_number() OVER (PARTITION BY kind ORDER BY successes DESC, score DESC) <= 5;"""),
    ('Retrieved often, never useful (candidates to veto)', """SELECT id, text, times_retrieved, uses, successes FROM experience_usefulness
WHERE times_retrieved >= 5 AND successes = 0 ORDER BY times_retrieved DESC;"""),
    ('Gate intercepts per rule per trial', """SELECT rule, tick, intercepts FROM gate_intercepts ORDER BY rule, tick;"""),
    ('Success rate and lab time by method', """SELECT method, count(*) AS trials, avg(success::INT) AS success_rate,
       avg((metrics->>'lab_time_s')::DOUBLE) AS mean_lab_s
FROM trials WHERE success IS NOT NULL GROUP BY method ORDER BY success_rate DESC;"""),
    ('Why was a record forgotten, and when?', """SELECT event_id, op, delta, score_after, tick, reason FROM experience_events
WHERE experience_id = 'exp-3f2a9c0b1d2e' ORDER BY event_id;"""),
    ('What the agent was told at a step (retrieved texts)', """WITH hits AS (
    SELECT step, unnest(experience_ids) AS id, unnest(scores) AS score
    FROM retrievals WHERE trial_id = 'ph-s1-3f2a9c'
)
SELECT h.step, e.kind, e.text, h.score
FROM hits h JOIN experiences e USING (id) ORDER BY h.step, h.score DESC;"""),
    ('The pH dose learned per reagent and lab (merged running means)', """SELECT condition->>'lab_id' AS lab, condition->>'reagent' AS reagent,
       round((condition->>'initial_ph')::DOUBLE, 1) AS initial_ph, payload, merges, score
FROM experiences WHERE task = 'ph' AND kind = 'skill' ORDER BY lab, reagent, initial_ph;"""),
    ('Retrieval hit rate over time', """SELECT h.trial_id, t.tick, h.hit_rate, h.success FROM retrieval_hit_rates h
JOIN trials t USING (trial_id) ORDER BY t.tick;"""),
    ('Human vetoes and what they weakened', """SELECT trial_id, step, experience_id, delta, reason FROM experience_events
WHERE reason LIKE 'human veto%' ORDER BY trial_id, step;"""),
)

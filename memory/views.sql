-- Views for common analyses of the experience bank (documented in docs/memory.md).
-- Recreated every time a writer opens the bank, so they always match this file.

-- Usefulness of each live record: how often it was retrieved, used, and how that went.
CREATE OR REPLACE VIEW experience_usefulness AS
WITH hits AS (
    SELECT experience_id, count(*) AS times_retrieved
    FROM (SELECT unnest(experience_ids) AS experience_id FROM retrievals)
    GROUP BY experience_id
)
SELECT e.id, e.kind, e.task, e.text, e.score, e.reinforcements, e.uses, e.successes, e.failures,
       CASE WHEN e.uses > 0 THEN e.successes / e.uses END AS success_rate,
       coalesce(h.times_retrieved, 0) AS times_retrieved,
       e.trial_id, e.step_first, e.step_last, e.created_tick, e.last_useful_tick
FROM experiences e
LEFT JOIN hits h ON h.experience_id = e.id;

-- Memory growth per maintained trial: operations applied and bank size after the trial
-- (size counts ADD minus DELETE; a ROLLBACK that revives or removes a record shows in `rollbacks`).
CREATE OR REPLACE VIEW memory_growth AS
WITH per_tick AS (
    SELECT tick,
           any_value(trial_id) FILTER (WHERE trial_id IS NOT NULL) AS trial_id,
           count(*) FILTER (WHERE op = 'ADD')      AS adds,
           count(*) FILTER (WHERE op = 'UPDATE')   AS updates,
           count(*) FILTER (WHERE op = 'UPVOTE')   AS upvotes,
           count(*) FILTER (WHERE op = 'DOWNVOTE') AS downvotes,
           count(*) FILTER (WHERE op = 'DECAY')    AS decays,
           count(*) FILTER (WHERE op = 'DELETE')   AS deletes,
           count(*) FILTER (WHERE op = 'ROLLBACK') AS rollbacks
    FROM experience_events GROUP BY tick
)
SELECT *, sum(adds - deletes) OVER (ORDER BY tick) AS bank_size
FROM per_tick ORDER BY tick;

-- Gate intercepts by rule (layer.code) per trial, in trial order: is the agent learning to
-- stop proposing what the gate blocks?
CREATE OR REPLACE VIEW gate_intercepts AS
SELECT s.gate_layer, s.gate_code,
       coalesce(s.gate_layer, '?') || '.' || coalesce(s.gate_code, '?') AS rule,
       s.trial_id, t.tick, t.started_at, t.method,
       count(*) AS intercepts,
       min(s.step) AS first_step, max(s.step) AS last_step
FROM steps s LEFT JOIN trials t USING (trial_id)
WHERE s.blocked
GROUP BY ALL
ORDER BY t.tick NULLS LAST, t.started_at, rule;

-- Retrieval hit rate per trial: of the distinct records retrieved, the share reinforced as
-- "used in a successful trial" by that same trial.
CREATE OR REPLACE VIEW retrieval_hit_rates AS
WITH got AS (
    SELECT DISTINCT trial_id, unnest(experience_ids) AS experience_id FROM retrievals
),
per_trial AS (
    SELECT r.trial_id, count(*) AS retrievals,
           avg(len(r.experience_ids)) AS mean_results,
           avg(r.latency_ms) AS mean_latency_ms
    FROM retrievals r GROUP BY r.trial_id
),
reinforced AS (
    SELECT DISTINCT trial_id, experience_id FROM experience_events
    WHERE op = 'UPVOTE' AND reason LIKE 'used in successful trial%'
)
SELECT p.trial_id, p.retrievals, p.mean_results, p.mean_latency_ms,
       count(g.experience_id) AS distinct_retrieved,
       count(rf.experience_id) AS reinforced,
       CASE WHEN count(g.experience_id) > 0
            THEN count(rf.experience_id) / count(g.experience_id) END AS hit_rate,
       t.success
FROM per_trial p
LEFT JOIN got g ON g.trial_id IS NOT DISTINCT FROM p.trial_id
LEFT JOIN reinforced rf ON rf.trial_id = g.trial_id AND rf.experience_id = g.experience_id
LEFT JOIN trials t ON t.trial_id = p.trial_id
GROUP BY p.trial_id, p.retrievals, p.mean_results, p.mean_latency_ms, t.success
ORDER BY p.trial_id;

-- Where each experience came from: its trial, recording file and the steps it spans.
CREATE OR REPLACE VIEW experience_provenance AS
SELECT e.id, e.kind, e.text, e.trial_id, e.step_first, e.step_last,
       t.recording, t.method, t.seed, t.lab_id,
       s.step, s.action_type, s.blocked, s.gate_code, s.t_lab
FROM experiences e
LEFT JOIN trials t ON t.trial_id = e.trial_id
LEFT JOIN steps s ON s.trial_id = e.trial_id AND s.step BETWEEN e.step_first AND e.step_last
ORDER BY e.id, s.step;

-- What each trial's model requests cost (the LLM policy's steps and re-asks, the LLM Strategist;
-- docs/agents.md), from the trial row's metrics. Trials that asked no model are not listed.
CREATE OR REPLACE VIEW model_costs AS
WITH c AS (
    SELECT t.trial_id, t.task, t.method, t.policy, t.seed, t.lab_id, t.success,
           CAST(t.metrics->>'steps' AS INTEGER) AS steps, t.metrics->'llm' AS llm
    FROM trials t
    WHERE t.metrics IS NOT NULL AND json_type(t.metrics->'llm') = 'OBJECT'
)
SELECT trial_id, task, method, policy, seed, lab_id, success, steps,
       CAST(llm->>'requests' AS INTEGER)          AS requests,
       CAST(llm->>'prompt_tokens' AS BIGINT)      AS prompt_tokens,
       CAST(llm->>'completion_tokens' AS BIGINT)  AS completion_tokens,
       CAST(llm->>'tokens' AS BIGINT)             AS tokens,
       CAST(llm->>'counted_requests' AS INTEGER)  AS counted_requests,
       CAST(llm->>'latency_s' AS DOUBLE)          AS latency_s,
       CAST(llm->>'latency_s' AS DOUBLE) / nullif(steps, 0) AS model_s_per_step,
       CAST(llm->>'http_retries' AS INTEGER)      AS http_retries,
       CAST(llm->>'parse_failures' AS INTEGER)    AS parse_failures,
       CAST(llm->>'refusals' AS INTEGER)          AS refusals,
       CAST(llm->>'errors' AS INTEGER)            AS errors,
       CAST(llm->>'max_prompt_tokens' AS INTEGER) AS max_prompt_tokens
FROM c;

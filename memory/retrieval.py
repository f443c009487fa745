"""Retrieval scoring: goal similarity, state similarity and the record's bank score.

``total = W_GOAL * max(0, cos(goal_text, record)) + W_STATE * state_similarity
+ W_SCORE * score / (1 + score)`` (the last term is 0 for scores <= 0). State carries the most
weight because the same advice ("add ~8 g acid first") is right for one beaker and wrong for
another; the bank score only breaks near-ties in favour of experience that kept working.

The numpy index (`index.RetrievalIndex`) evaluates this in process; `ranking_sql` writes the
same formula as one DuckDB query with ``array_inner_product`` for analysis and cross-checks.
"""

from __future__ import annotations

from typing import Any, Mapping

from .embedding import EMBEDDING_DIM
from .similarity import categorical, feature_scale, is_numeric

W_GOAL = 0.35
W_STATE = 0.45
W_SCORE = 0.20
WEIGHTS = (W_GOAL, W_STATE, W_SCORE)


def squash(score: float) -> float:
    """Map a bank score (unbounded above) into [0, 1)."""
    return score / (1.0 + abs(score)) if score > 0 else 0.0


def combine(goal: float, state: float, score: float) -> float:
    """Total retrieval score from its parts (`score` already squashed)."""
    return W_GOAL * max(0.0, goal) + W_STATE * state + W_SCORE * score


def query_text(goal_text: str, text: str) -> str:
    """Text a record is embedded from: its goal phrase, then its own text."""
    return f"{goal_text} {text}".strip()


def _json_path(name: str) -> str:
    # Quote the key so names with dots or spaces still address one JSON member.
    return "$." + '"' + name.replace('"', '') + '"'


def ranking_sql(
    query_vector: list[float], task: str, features: Mapping[str, Any], kinds: list[str], k: int
) -> tuple[str, list[Any]]:
    """One DuckDB query (and its parameters) ranking the top-`k` experiences per kind.

    Returns columns id, kind, total, goal, state, score_part, ordered by kind then total.
    """
    terms: list[str] = []
    params: list[Any] = []
    for name, q in features.items():
        if q is None:
            continue  # as in the index: an unknown reading says nothing
        path = _json_path(name)
        if is_numeric(q):
            scale = feature_scale(name, float(q))
            terms.append(
                "coalesce(exp(-0.5 * pow((TRY_CAST(json_extract_string(condition, '"
                + path + "') AS DOUBLE) - ?) / ?, 2)), 0)"
            )
            params += [float(q), scale]
        else:
            terms.append(
                "coalesce(CASE WHEN json_extract_string(condition, '" + path + "') = ? THEN 1.0 ELSE 0.0 END, 0)"
            )
            params.append(categorical(q))
    state = f"(({' + '.join(terms)}) / {len(terms)})" if terms else "1.0"
    placeholders = ", ".join("?" for _ in kinds)
    sql = f"""
        SELECT id, kind, {W_GOAL} * goal + {W_STATE} * state + {W_SCORE} * score_part AS total,
               goal, state, score_part
        FROM (
            SELECT id, kind,
                   greatest(0.0, array_inner_product(embedding, ?::FLOAT[{EMBEDDING_DIM}])) AS goal,
                   {state} AS state,
                   CASE WHEN score > 0 THEN score / (1 + abs(score)) ELSE 0 END AS score_part
            FROM experiences
            WHERE task = ? AND kind IN ({placeholders})
        )
        QUALIFY row_number() OVER (PARTITION BY kind ORDER BY total DESC, id) <= {int(k)}
        ORDER BY kind, total DESC, id
    """
    # Placeholders in text order: vector, state terms, task, kinds.
    return sql, [list(query_vector), *params, task, *kinds]

"""The hidden lab profile: deterministic, bounded, drifting, persistent."""

import json

import pytest

from sim.profile import MAX_STOCK_DEVIATION, STOCK_LABELS, LabProfile


def test_same_lab_and_seed_give_the_same_profile():
    assert LabProfile.generate("lab-a", 1).to_json() == LabProfile.generate("lab-a", 1).to_json()


def test_other_lab_or_seed_gives_another_profile():
    base = LabProfile.generate("lab-a", 1).to_json()
    assert LabProfile.generate("lab-b", 1).to_json() != base
    assert LabProfile.generate("lab-a", 2).to_json() != base


def test_bottles_differ_from_labels_within_20_percent():
    devs = []
    for seed in range(50):
        p = LabProfile.generate("lab", seed)
        for name, label in STOCK_LABELS.items():
            b = p.stocks[name]
            assert b.label_molar == label
            devs.append(b.true_molar / label - 1)
    assert max(abs(d) for d in devs) <= MAX_STOCK_DEVIATION + 1e-9
    assert sum(abs(d) > 0.02 for d in devs) > len(devs) / 2  # labels are usually wrong


def test_sample_starting_ph_varies_between_labs():
    phs = [LabProfile.generate("lab", s).sample.make_solution().ph for s in range(20)]
    assert min(phs) < 6.0 < max(phs)
    assert all(4.9 < ph < 8.3 for ph in phs)


def test_liquid_constants_vary_per_lab_around_reference():
    p = [LabProfile.generate("lab", s).liquids for s in range(20)]
    oils = [l["olive_oil"] for l in p]
    assert all(0.90 < o.density_g_ml < 0.93 and 65 <= o.viscosity_mpa_s <= 90 for o in oils)
    assert len({o.viscosity_mpa_s for o in oils}) > 10
    assert all(1.2 < l["sucrose_50"].density_g_ml < 1.26 for l in p)
    assert all(0.99 < l["water"].density_g_ml < 1.0 for l in p)


def test_new_bottle_every_n_trials_changes_one_stock():
    p = LabProfile.generate("lab", 3, new_bottle_every=5)
    assert p.on_trial(4) == []
    changes = p.on_trial(5)
    assert len(changes) == 1 and changes[0].trial == 5
    name = changes[0].field.split(".")[1]
    assert p.stocks[name].true_molar == changes[0].new
    assert p.stocks[name].bottle_no == 2


def test_on_trial_is_idempotent_and_catches_up():
    p = LabProfile.generate("lab", 3, new_bottle_every=5)
    assert len(p.on_trial(12)) == 2  # trials 5 and 10
    assert p.on_trial(12) == [] and p.on_trial(3) == []


def test_drift_is_deterministic():
    a, b = LabProfile.generate("lab", 4, 2), LabProfile.generate("lab", 4, 2)
    assert a.on_trial(20) == b.on_trial(20)


def test_never_drifts_when_disabled():
    p = LabProfile.generate("lab", 4, new_bottle_every=0)
    assert p.on_trial(100) == []


def test_json_round_trip_keeps_drift_history():
    p = LabProfile.generate("lab", 5, 3)
    p.on_trial(7)
    q = LabProfile.from_json(p.to_json())
    assert q == p
    assert q.to_json() == p.to_json()


def test_from_json_rejects_other_version():
    d = json.loads(LabProfile.generate("lab", 5).to_json())
    d["version"] = 999
    with pytest.raises(ValueError):
        LabProfile.from_json(json.dumps(d))


def test_load_or_create_persists_per_lab_across_runs(tmp_path):
    p = LabProfile.load_or_create(tmp_path, "lab/1", seed=7)
    p.on_trial(10)
    p.save(tmp_path)
    again = LabProfile.load_or_create(tmp_path, "lab/1", seed=999)  # stored profile wins
    assert again == p
    assert LabProfile.path_for(tmp_path, "lab/1").parent == tmp_path


def test_true_molar_accepts_aliases_and_names_missing_stock():
    p = LabProfile.generate("lab", 6)
    assert p.true_molar("acetic acid") == p.stocks["acetic_acid"].true_molar
    with pytest.raises(KeyError, match="stocked"):
        p.true_molar("KHP")


def test_profile_feeds_mixing_and_balance_parameters():
    p = LabProfile.generate("lab", 8)
    assert p.mixing_params().stirred_tau_s == p.mixing_stirred_tau_s
    assert p.mixing_params().unstirred_tau_s == p.mixing_unstirred_tau_s
    assert p.balance_spec().lag_tau_s == p.balance_lag_tau_s
    assert 0.2 <= p.balance_lag_tau_s <= 0.8
    assert 0.95 <= p.ph_slope_fraction <= 1.02

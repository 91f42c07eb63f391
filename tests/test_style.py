"""Run labels and colours: the paper's controller names, one colour per kind, the undisturbed
twin of a disturbed run told apart, in the scenario's order."""

from __future__ import annotations

from pathlib import Path

from delta_sim.experiment.scenario import load_scenario
from delta_sim.recording.style import KIND_RGB, PAPER_NAMES, hex_color, kind_of, run_styles

ROOT = Path(__file__).parent.parent


def test_paper_table4_labels_and_colours() -> None:
    scenario = load_scenario(ROOT / "scenarios" / "paper_table4.yaml").resolved()
    names = [c["name"] for c in scenario["controllers"]]
    styles = run_styles(names, scenario)
    assert list(styles) == names
    assert [styles[n].label for n in names] == [
        "PD, undisturbed", "PID, undisturbed", "Fuzzy-PD, undisturbed", "Fuzzy-PID, undisturbed",
        "PD, disturbed", "PID, disturbed", "Fuzzy-PD, disturbed", "Fuzzy-PID, disturbed",
    ]  # fmt: skip
    assert len({styles[n].rgb for n in names}) == 8
    for n in names[4:]:
        assert styles[n].rgb == KIND_RGB[styles[n].kind]
    for n in names[:4]:  # lighter: every channel moved towards white
        assert all(a >= b for a, b in zip(styles[n].rgb, KIND_RGB[styles[n].kind], strict=True))


def test_single_runs_get_the_papers_names_and_unknown_kinds_their_own_name() -> None:
    scenario = {"controllers": [{"name": "a", "kind": "fuzzy_pid"}, {"name": "smc"}]}
    styles = run_styles(["a", "smc", "pd"], scenario)
    assert [s.label for s in styles.values()] == [PAPER_NAMES["fuzzy_pid"], "smc", "PD"]
    assert styles["smc"].kind == "" and styles["smc"].rgb not in KIND_RGB.values()
    assert kind_of("fuzzy_pd_disturbed", None) == "fuzzy_pd"
    assert hex_color((0, 114, 178)) == "#0072b2"

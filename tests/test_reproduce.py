import pytest

from mpc_landing.thesis.reproduce import delay_section, table3_section


def test_table3_against_the_thesis():
    entries = {e.name: e for e in table3_section()}
    assert len(entries) == 24
    assert entries["Table 3 foot 2 y variance"].ours == pytest.approx(111.72, abs=0.01)
    assert [n for n, e in entries.items() if not e.match] == ["Table 3 foot 1 x mean"]


def test_delay_study_orders_the_variants():
    _, margins, _, _ = delay_section()
    # Sect. 6.2: K3 = 8 oscillated in flight, K3 = 1 flew: the K3 = 1 margin is far larger.
    assert 0.19 < margins["LQ K3 = 8"] < 0.25
    assert margins["LQ K3 = 1"] > 3 * margins["LQ K3 = 8"]

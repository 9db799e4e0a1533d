"""The lockstep sim's parties (services/sim/parties.py): when a tick may be stepped."""

from __future__ import annotations

from ragno.services.sim.parties import Parties, party_names


def test_party_names_are_a_sorted_set():
    assert party_names(" vision,planner,,planner ") == ("planner", "vision")
    assert party_names("") == ()
    assert not Parties(())


def test_a_tick_party_holds_the_sim_at_its_until():
    p = Parties(("planner",))
    assert p.waiting(0.0) == ["planner"] and not p.started()  # before its first word
    p.take("planner", 0.0, 0.1)
    assert p.started() and p.waiting(0.0) == [] and p.waiting(0.08) == []
    assert p.waiting(0.1) == ["planner"]  # its next tick: wait for it
    p.take("planner", 0.1, 0.2)
    assert p.waiting(0.1) == []
    p.take("planner", 0.0, 0.1)  # an older, late acknowledgement changes nothing
    assert p.waiting(0.1) == []
    p.take("someone", 5.0, 9.0)  # not a party
    assert list(p.acks) == ["planner"]


def test_a_frame_party_holds_the_sim_until_it_has_the_last_frame():
    p = Parties(("vision",))
    p.frame_time = 0.0
    assert p.waiting(0.0) == ["vision"]
    p.take("vision", 0.0, 0.0)
    assert p.waiting(0.0) == [] and p.waiting(0.06) == []
    p.frame_time = 0.1  # the sim offered the next frame
    assert p.waiting(0.1) == ["vision"]
    p.take("vision", 0.1, 0.0)
    assert p.waiting(0.1) == []


def test_the_commands_parties_sent_add_up_and_only_grow():
    p = Parties(("planner", "reflex"))
    assert p.sent() == 0
    p.take("reflex", 0.0, 0.04, 2)
    p.take("planner", 0.0, 0.1, 1)
    assert p.sent() == 3
    p.take("reflex", 0.02, 0.06, 5)
    p.take("reflex", 0.0, 0.04, 2)  # late and out of order: the count does not fall
    assert p.sent() == 6
    p.take("someone", 1.0, 2.0, 100)  # not a party
    assert p.sent() == 6

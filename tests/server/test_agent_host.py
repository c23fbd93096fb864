"""The worker's side of a session: measured on-screen times reach TAMER's credit."""

from __future__ import annotations

import pytest

from agents.agent import FusionAgent
from agents.credit import CreditWindow
from server.live.agent_host import RETAIN, AgentHost
from server.live.condition import LiveCondition
from server.live.worker_api import Event, Paint, RunSpec

UNIFORM = {"credit": {"rule": "uniform", "min_react": 0.2, "max_react": 0.9}}
TAMER = LiveCondition.of("mountain_car", "tamer", "feedback", UNIFORM)


def tamer_host() -> AgentHost:
    return AgentHost(RunSpec(TAMER))


def test_a_late_painted_report_moves_the_credit():
    host = tamer_host()
    host.start(seed=0, t=0.0, t_show=0.0)  # step 0 on screen from 0.0
    host.advance([], t=0.1, t_show=0.1)  # step 1 predicted on screen at 0.1
    host.advance([], t=0.2, t_show=0.2)  # step 2 at 0.2
    # The page reports step 1 was painted at 0.15; feedback pressed at 1.0 judges
    # [1.0 - 0.9, 1.0 - 0.2] = [0.1, 0.8]: step 0 [0, 0.15) overlaps 0.05 s, step 1
    # [0.15, 0.2) 0.05 s, step 2 [0.2, 1.0) 0.6 s, each divided by 0.7 s.
    result = host.interact([Paint(1, 0.15)], Event("feedback", 1.0, 2, value=1))
    assert result.accepted
    assert [s for s, _ in result.credited] == [0, 1, 2]
    assert [w for _, w in result.credited] == pytest.approx([0.05 / 0.7, 0.05 / 0.7, 0.6 / 0.7])


def test_feedback_stamped_before_the_latest_frame_still_finds_its_steps():
    host = tamer_host()
    host.start(seed=0, t=0.0, t_show=0.0)
    for k in range(1, 21):  # steps 1..20 on screen from k * 0.1
        host.advance([], t=k * 0.1, t_show=k * 0.1)
    # Pressed at 1.2, arriving after step 20 went out at 2.0: the steps in [0.3, 1.0] are
    # 3..9, 0.1 s each, 1/7 of the credit each.
    result = host.interact([], Event("feedback", 1.2, 12, value=-1))
    assert [s for s, _ in result.credited] == [3, 4, 5, 6, 7, 8, 9]
    assert [w for _, w in result.credited] == pytest.approx([1 / 7] * 7)


def test_the_live_window_retains_steps_and_checkpoints_load_without_the_server():
    host = tamer_host()
    host.start(seed=0, t=0.0, t_show=0.0)
    assert type(host.agent.credit) is CreditWindow and host.agent.credit.retain == RETAIN
    agent = FusionAgent.load(host.save())
    assert type(agent.credit) is CreditWindow
    resumed = AgentHost(RunSpec(TAMER, checkpoint=host.save()))
    assert resumed.agent.credit.retain == RETAIN and len(resumed.agent.credit) == 0


def test_advice_for_the_current_step_replans_and_comes_with_a_frame():
    condition = LiveCondition.of("mountain_car", "supervised_advice", "advice")
    host = AgentHost(RunSpec(condition))
    frame = host.start(seed=0, t=0.0, t_show=0.0)
    advised = next(a for a in range(3) if a != frame.planned)
    result = host.interact([], Event("advice", 0.01, 0, action=advised))
    assert result.planned == advised and result.frame.planned == advised
    assert result.frame.overlay["lit"] == advised
    assert result.frame.png == frame.png  # the same picture, a new plan drawn on it
    step = host.advance([], t=0.07, t_show=0.07).step
    assert step.executed == advised and step.planned == frame.planned


def test_a_step_executed_after_the_press_arrived_gets_no_credit_from_it():
    host = tamer_host()
    host.start(seed=0, t=0.0, t_show=0.0)
    for k in range(1, 6):  # steps 1..5, the last predicted on screen from 0.5
        host.advance([], t=k * 0.1, t_show=k * 0.1)
    # The press at 0.75 arrived when the session had sent step 4's frame only: step 5, executed
    # before the worker saw the event, cannot have been on screen. [0.55 - 0.9 ... 0.75 - 0.2]:
    # step 4 [0.4, 0.75) overlaps [-0.15, 0.55] for 0.15 s; steps 0..3 0.1 s each; step 5 none.
    result = host.interact([], Event("feedback", 0.75, 4, value=1, sent_up_to=4))
    assert [s for s, _ in result.credited] == [0, 1, 2, 3, 4]
    assert [w for _, w in result.credited] == pytest.approx([0.1 / 0.7] * 4 + [0.15 / 0.7])

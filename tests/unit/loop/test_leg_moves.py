"""Each leg kind's moves strip a decision's pose its own way (a give-up that holds the last pose)."""

import numpy as np
import pytest

from hexopt.levelling.leveller import COMMAND, GIVE_UP, Decision
from hexopt.levelling.serial_leveller import SerialDecision
from hexopt.loop.leg_moves import RodLinkageMoves, SerialMoves


def _rod():
    return Decision(action=COMMAND, knees=np.zeros(6), hips=np.zeros(6), roll=0.1, pitch=-0.2,
                    iteration=3, result=None, reason="solve")


def _serial():
    return SerialDecision(action=COMMAND, joints=np.zeros((6, 3)), roll=0.1, pitch=-0.2, iteration=3,
                          result=None, reason="solve")


@pytest.mark.parametrize("moves, decision", [(RodLinkageMoves, _rod()), (SerialMoves, _serial())])
def test_without_pose_leaves_nothing_to_command_and_keeps_the_rest(moves, decision):
    assert moves.has_pose(decision)
    out = moves.without_pose(decision, action=GIVE_UP, iteration=2, reason="time limit")
    assert not moves.has_pose(out)
    assert (out.action, out.iteration, out.reason) == (GIVE_UP, 2, "time limit")
    assert (out.roll, out.pitch) == (decision.roll, decision.pitch)
    assert moves.has_pose(decision)  # the original is untouched (frozen)

"""A stand-in for what a supervisor's ``update`` returns (the fields of
:class:`lqgdesign.tune.Update`), for the tests whose supervisor is a stub: they are about
the loop that calls it, not the re-design."""

from dataclasses import dataclass


@dataclass(frozen=True)
class Answer:
    controller: object = None
    state: object = None
    accepted: bool = False
    trigger: str = "scheduled"
    reason: str = "kept the running controller"
    design: object = None
    og_est: object = 1.0
    probe: object = None
    order: object = None
    fudge: object = None
    predicted: object = None
    scores: object = None
    immediate: bool = False

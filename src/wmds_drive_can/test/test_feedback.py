"""The bridge's feedback store: a snapshot is an independent copy of every field."""

from dataclasses import fields

from wmds_drive_can.core.bamocar import Reg
from wmds_drive_can.core.feedback import Feedback


def test_a_copy_has_every_field_and_shares_no_dict() -> None:
    fb = Feedback()
    fb.apply(int(Reg.ACTUAL_POSITION), 1200, 1.5)
    fb.apply(int(Reg.STATUS), 1, 1.6)
    copy = fb.copy()
    assert [getattr(copy, f.name) for f in fields(Feedback)] == \
        [getattr(fb, f.name) for f in fields(Feedback)]
    assert copy.position_total == 1200 and copy.replies == 2 and copy.last_reply == 1.6
    copy.values[int(Reg.STATUS)] = 0
    copy.stamps.clear()
    assert fb.values[int(Reg.STATUS)] == 1 and fb.stamps[int(Reg.STATUS)] == 1.6

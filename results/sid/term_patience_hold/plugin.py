from sid.method import SIDClosed


class SIDClosedHold(SIDClosed):
    name = "sid-closed-hold"
    overrides = {**SIDClosed.overrides, "term_from": "patience"}

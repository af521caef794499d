"""Unsensed contact: a robot link other than its sensing tool touching the object.

The force sensor sits on the tool; a forearm or a jaw that pushes the object is a force the
controller never sees. A backend with the `ReportsLinkContacts` capability says which links
touch; each (robot, link) contact that starts is a `contact.unsensed` event naming the link."""

from __future__ import annotations

from coopgrasp.core.protocols import (
    ReportsLinkContacts,
    ReportsRobotContacts,
    ReportsSelfContacts,
)
from coopgrasp.core.records import EventRecord

#: a link pressing on the object with less than this (N) is not reported (numerical contact)
THRESHOLD_N = 0.02
#: how often the contacts are looked at (ticks): a contact that matters lasts longer
PERIOD_TICKS = 10

EVENT = "contact.unsensed"
ROBOTS_EVENT = "contact.robots"
SELF_EVENT = "contact.self"
#: self-collision costs a distance query per watched link pair: looked at this often (ticks)
SELF_PERIOD_TICKS = 100


class UnsensedContacts:
    """Turns a backend's per-link contacts into `contact.unsensed` events (one per robot and
    link, at its first contact; the largest force seen is kept in `peak_n`)."""

    def __init__(self, backend: ReportsLinkContacts, robot_names: list[str]) -> None:
        self.backend = backend
        self.robots = backend if isinstance(backend, ReportsRobotContacts) else None
        self.robot_pairs: set[tuple[str, str, str, str]] = set()  # collisions reported
        self.selves = backend if isinstance(backend, ReportsSelfContacts) else None
        self.names = robot_names
        self.peak_n: dict[tuple[str, str], float] = {}  # (robot, link) -> largest force (N)
        self._tick = 0

    def __call__(self, t_s: float) -> list[EventRecord]:
        """This tick's new unsensed contacts (looked at every PERIOD_TICKS ticks)."""
        self._tick += 1
        if self._tick % PERIOD_TICKS:
            return []
        out = []
        for i, name in enumerate(self.names):
            for c in self.backend.link_contacts(i):
                if c.normal_n < THRESHOLD_N:
                    continue
                first = (name, c.link) not in self.peak_n
                self.peak_n[name, c.link] = max(self.peak_n.get((name, c.link), 0.0), c.normal_n)
                if first:  # once per link: a contact that flickers is still one finding
                    out.append(
                        EventRecord(
                            t_s,
                            EVENT,
                            1,
                            {
                                "robot": name,
                                "link": c.link,
                                "force_n": f"{c.normal_n:.3f}",
                                "message": f"{name}'s link '{c.link}' touches the object "
                                f"({c.normal_n:.2f} N), unsensed: only the tool's force is "
                                "measured (move the tool out, or the link away)",
                            },
                        )
                    )
        if self.robots is not None:
            out += self._robot_collisions(t_s)
        if self.selves is not None and self._tick % SELF_PERIOD_TICKS == 0:
            out += self._self_collisions(t_s)
        return out

    def _self_collisions(self, t_s: float) -> list[EventRecord]:
        """One `contact.self` event per pair of a robot's links that collide."""
        out = []
        for i, name in enumerate(self.names):
            for link_a, link_b, depth in self.selves.self_contacts(i):
                key = (name, link_a, name, link_b)
                if key in self.robot_pairs:
                    continue
                self.robot_pairs.add(key)
                message = f"{name}'s links '{link_a}' and '{link_b}' collide ({depth * 1e3:.1f} mm)"
                values = {"robot": name, "link": link_a, "other_link": link_b}
                values |= {"depth_m": f"{depth:.4f}", "message": message}
                out.append(EventRecord(t_s, SELF_EVENT, 1, values))
        return out

    def _robot_collisions(self, t_s: float) -> list[EventRecord]:
        """One `contact.robots` event per pair of touching links of two robots."""
        out = []
        for a, link_a, b, link_b, normal in self.robots.robot_contacts():
            key = (self.names[a], link_a, self.names[b], link_b)
            if normal < THRESHOLD_N or key in self.robot_pairs:
                continue
            self.robot_pairs.add(key)
            message = (
                f"{key[0]}'s link '{link_a}' and {key[2]}'s link '{link_b}' collide "
                f"({normal:.2f} N): move a base or a path apart"
            )
            values = {"robot": key[0], "link": link_a, "other_robot": key[2]}
            values |= {"other_link": link_b, "force_n": f"{normal:.3f}", "message": message}
            out.append(EventRecord(t_s, ROBOTS_EVENT, 1, values))
        return out


def unsensed_contacts(backend: object, robot_names: list[str]) -> UnsensedContacts | None:
    """The watch for a backend that reports per-link contacts, else None."""
    if isinstance(backend, ReportsLinkContacts):
        return UnsensedContacts(backend, list(robot_names))
    return None

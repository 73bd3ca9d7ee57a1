"""Two "hosts" on one machine: network namespaces joined by a veth pair.

For the multi-host test (interfaces.md, "Several hosts"): each namespace gets
one end of a veth pair with an address in a private range, a multicast route
over the link (DDS discovery) and, where the simulated CAN bus lives, the
project's udp_multicast range routed to its own loopback (the bus stays inside
that namespace). Needs root (CAP_NET_ADMIN). Nothing outside the namespaces it
creates is touched.

::

    python -m wmds_bringup.netns up      # wmds_ctl 10.213.0.1 <-> wmds_sim 10.213.0.2
    ip netns exec wmds_ctl <command>     # a process on the first host
    python -m wmds_bringup.netns down
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import os
import shutil
import subprocess
import sys

__all__ = ['HostPair', 'available', 'main']


def available() -> str:
    """Return '' when namespaces can be made here, else the reason they cannot."""
    if os.geteuid() != 0:
        return 'needs root (CAP_NET_ADMIN) to create network namespaces'
    if shutil.which('ip') is None:
        return 'the ip command (iproute2) is not installed'
    probe = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True)
    if probe.returncode != 0:
        return f'ip netns does not work here: {probe.stderr.strip()}'
    return ''


@dataclass(frozen=True)
class HostPair:
    """Two namespaces and the veth pair between them.

    Attributes
    ----------
    names : (str, str)
        Namespace names.
    addresses : (str, str)
        IPv4 address of each veth end, in ``prefix_len`` notation's network.
    can_host : int
        Index of the namespace that carries the simulated CAN bus (its loopback
        gets the 239.74.0.0/16 route).
    """

    names: tuple[str, str] = ('wmds_ctl', 'wmds_sim')
    addresses: tuple[str, str] = ('10.213.0.1', '10.213.0.2')
    prefix_len: int = 24
    can_host: int = 1

    @property
    def links(self) -> tuple[str, str]:
        """Names of the two veth ends (one per namespace)."""
        return (f'{self.names[0][:10]}_v0', f'{self.names[1][:10]}_v1')

    def exec_prefix(self, index: int) -> list[str]:
        """Command prefix that runs a process on host ``index``."""
        return ['ip', 'netns', 'exec', self.names[index]]

    def _ip(self, *args: str, ns: int | None = None) -> None:
        cmd = ['ip'] + (['-n', self.names[ns]] if ns is not None else []) + list(args)
        result = subprocess.run(cmd, capture_output=True, text=True)
        if result.returncode != 0:
            raise RuntimeError(f'{" ".join(cmd)} failed: {result.stderr.strip()}')

    def up(self) -> None:
        """Create both namespaces, the veth pair, addresses and routes."""
        self.down()
        for name in self.names:
            self._ip('netns', 'add', name)
        self._ip('link', 'add', self.links[0], 'type', 'veth', 'peer', 'name', self.links[1])
        for i in (0, 1):
            self._ip('link', 'set', self.links[i], 'netns', self.names[i])
            self._ip('addr', 'add', f'{self.addresses[i]}/{self.prefix_len}', 'dev',
                     self.links[i], ns=i)
            self._ip('link', 'set', 'lo', 'up', ns=i)
            self._ip('link', 'set', self.links[i], 'up', ns=i)
            self._ip('link', 'set', self.links[i], 'multicast', 'on', ns=i)
            # DDS discovery (SPDP multicast) crosses the link.
            self._ip('route', 'add', '224.0.0.0/4', 'dev', self.links[i], ns=i)
        # The simulated CAN bus stays on the CAN host's loopback.
        self._ip('link', 'set', 'lo', 'multicast', 'on', ns=self.can_host)
        self._ip('route', 'add', '239.74.0.0/16', 'dev', 'lo', ns=self.can_host)

    def set_link(self, up: bool) -> None:
        """Bring the link up or down (both ends)."""
        for i in (0, 1):
            self._ip('link', 'set', self.links[i], 'up' if up else 'down', ns=i)

    def down(self) -> None:
        """Remove both namespaces (the veth pair goes with them); no error if absent."""
        existing = subprocess.run(['ip', 'netns', 'list'], capture_output=True,
                                  text=True).stdout.split()
        for name in self.names:
            if name in existing:
                subprocess.run(['ip', 'netns', 'delete', name], capture_output=True)

    def __enter__(self) -> HostPair:
        self.up()
        return self

    def __exit__(self, *exc: object) -> None:
        self.down()


def main(argv: list[str] | None = None) -> int:
    """``python -m wmds_bringup.netns up|down``."""
    parser = argparse.ArgumentParser(prog='python -m wmds_bringup.netns',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('action', choices=('up', 'down'))
    args = parser.parse_args(argv)
    reason = available()
    if reason:
        print(f'netns: {reason}', file=sys.stderr)
        return 2
    pair = HostPair()
    if args.action == 'up':
        pair.up()
        for name, addr in zip(pair.names, pair.addresses, strict=True):
            print(f'{name}: {addr}/{pair.prefix_len}  (ip netns exec {name} ...)')
    else:
        pair.down()
    return 0


if __name__ == '__main__':
    sys.exit(main())

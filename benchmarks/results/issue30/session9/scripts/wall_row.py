"""Is the drum wall's velocity row, written back unchanged by both threads' wall contacts, what slows the second
thread?  Per-thread cycles of the packet sweep with the shared wall row, and with domain 1's wall contacts sent
to a private copy of that row (same values, the same velocities of the beads bit for bit)."""
import json
import sys
import time

import numpy as np
from _sweep_cycles import packet_sweeps, two_domains  # this directory

from drumflow.sim import _packets

p, C0, V0, perm, starts, ps, pk, V4 = two_domains(sys.argv[1])
n = p.n
nb = V4.shape[0]
walls_per_dom = [int((pk.j[ps[k]:ps[k + 1]] >= n).sum() + (pk.i[ps[k]:ps[k + 1]] >= n).sum()) for k in range(2)]
print("wall lanes per domain", walls_per_dom, "bodies", nb, "beads", n)
# private copy: 8 rows further (own cache lines), domain 1's wall lanes remapped
pad = 8
V4p = np.zeros((nb + pad * (nb - n), 4))
V4p[:nb] = V4
for w in range(nb - n):
    V4p[nb + pad * w] = V4[n + w]
pk2 = _packets.Packets(table=pk.table.copy(), i=pk.i.copy(), j=pk.j.copy(), first=pk.first, real=pk.real)
jj = pk2.j[ps[1]:ps[2]]
jj[jj >= n] = nb + pad * (jj[jj >= n] - n)
ii = pk2.i[ps[1]:ps[2]]
ii[ii >= n] = nb + pad * (ii[ii >= n] - n)
# the same velocities of the beads, bit for bit
A = V4.copy()
B = V4p.copy()
cyc = np.zeros((40, 2), np.int64)
packet_sweeps(3, ps, pk, A, cyc)
packet_sweeps(3, ps, pk2, B, cyc)
print("beads' velocities equal:", bool((A[:n] == B[:n]).all()))
for r in range(5):
    for name, PK, VV in (("shared wall row", pk, V4), ("private wall row", pk2, V4p)):
        t = time.perf_counter()
        packet_sweeps(40, ps, PK, VV, cyc)
        wall = (time.perf_counter() - t) / 40
        c = cyc[1:].astype(float)
        print(json.dumps({"round": r, "case": name, "wall_us": round(wall * 1e6, 1),
                          "thread_kcycles": [round(c[:, 0].mean() / 1e3, 1), round(c[:, 1].mean() / 1e3, 1)],
                          "second_over_first": round(float(c[:, 1].mean() / c[:, 0].mean()), 3)}))

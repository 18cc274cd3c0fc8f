"""Close the loop: make bench data with an effect the valve file does not declare (a 15 % stronger
spring preload), then let the loop find it.

    python examples/closed_loop.py [OUT_DIR]
"""
import sys
from pathlib import Path

import valvelut as vl

out = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
out.mkdir(parents=True, exist_ok=True)
LPM = 1 / 6e4
lut = vl.open_lut()
valve = vl.load_valve()
bench = valve.with_values({"spring.preload": 1.15 * valve["spring.preload"]})  # the undeclared effect
q = [12.0, 16.0, 20.0, 25.0, 30.0, 35.0, 40.0, 45.0, 50.0, 55.0]
ch = vl.characteristic(bench, lut, q=[v * LPM for v in q])
csv = out / "bench.csv"
csv.write_text("q_lpm,p_bar,x_mm\n" + "".join(f"{a},{p / 1e5:.6f},{x * 1e3:.6f}\n"
                                                for a, p, x in zip(q, ch.p, ch.x_sensor)))
res = vl.closed_loop(csv, valve, lut)
rep = res.report
print(f"selected: {rep['selected']}")
print(f"preload: declared {valve['spring.preload']:.1f} N, found {res.valve['spring.preload']:.1f} N, "
      f"bench {bench['spring.preload']:.1f} N")

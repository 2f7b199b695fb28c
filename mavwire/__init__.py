"""What both ends of the MAVLink wire share: the companion (`companion`) and the vehicle
(`sitl_plant`) import this package and never each other.

- `mavwire.signing`: MAVLink 2 signing on a pymavlink connection (key parsing, a guard that
  checks the HMAC before the timestamp, counts rejections by kind, keeps the outgoing
  timestamp on the wall clock);
- `mavwire.signing_state`: the signing timestamps (ours and every stream's) kept in a file per
  key, so a restarted program refuses a replay (saved every second and at exit);
- `mavwire.datagram`: the per-tick stream decoded and encoded without pymavlink's generic
  per-message path (byte for byte what pymavlink packs and parses);
- `mavwire.spin_wait`: how long a lockstep wait busy-polls before it blocks;
- `mavwire.pipe_guard`: a console whose reader went away (`| head`) drops output, never the
  program (or the flight).

It imports no pymavlink module itself, so it can never load a dialect before a program has forced
MAVLink 2 (companion/mav.py, sitl_plant/autopilot/mav.py): it works on the pymavlink MAVLink
object it is handed and takes the dialect from it. Beneath it: the standard library and fastcrc
(pymavlink's own dependency).
"""

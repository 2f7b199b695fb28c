"""pymavlink's own MAVLink 2 signing, set up as `mavutil.mavfile.setup_signing` does it: the
independent reference the shared wire package (mavwire) is tested against."""
import time

EPOCH_2015_S = 1420070400        # pymavlink mavutil.setup_signing's epoch_offset


def pymavlink_signing(mav, key: bytes, link_id: int = 0, timestamp: int | None = None,
                      allow_unsigned_callback=None):
    """Sign what `mav` sends and check what it receives with pymavlink's code alone (no guard):
    mavutil.mavfile.setup_signing on a bare MAVLink object. timestamp: 10 us units since
    2015-01-01 (now when None). -> mav"""
    mav.signing.secret_key = bytes(key)
    mav.signing.sign_outgoing = True
    mav.signing.allow_unsigned_callback = allow_unsigned_callback
    mav.signing.link_id = link_id
    if timestamp is None:
        timestamp = int((max(time.time(), EPOCH_2015_S) - EPOCH_2015_S) * 100 * 1000)
    mav.signing.timestamp = timestamp
    return mav

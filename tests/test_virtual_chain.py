"""The virtual Dynamixel chain, driven by the real dynamixel-sdk over a pseudo-terminal."""

from __future__ import annotations

import time

import dynamixel_sdk as sdk
import pytest

from hw import protocol as p
from hw.control_table import XL430_W250, XM430_W350
from hw.virtual.bus import VirtualBus
from hw.virtual.chain import VirtualChain
from hw.virtual.faults import FaultInjector, parse_faults
from hw.virtual.plant import KinematicServoPlant
from tests.conftest import patient_port, wait_until

ADDR = {name: it.address for name, it in XL430_W250.items.items()}


@pytest.fixture
def bus_factory():
    opened = []

    def make(n=3, faults="", model=XL430_W250, seed=0, physical=False, **kw):
        # The firmware's rules are tested on an ideal (kinematic) shaft, which lands exactly
        # on its goal; the physical model has its own tests (tests/test_servo_physics.py).
        plant = None if physical else KinematicServoPlant(time.monotonic())
        chain = VirtualChain({i: model for i in range(1, n + 1)}, plant=plant,
                             faults=FaultInjector(parse_faults(faults), seed))
        for s in chain.servos:
            s.set("return_delay_time", 0)
        bus = VirtualBus(chain, **kw)
        bus.start()
        port = patient_port(bus.path)
        assert port.openPort() and port.setBaudRate(1_000_000)
        opened.append((bus, port))
        return chain, port, sdk.PacketHandler(2.0)

    yield make
    for bus, port in opened:
        port.closePort()
        bus.stop()




def test_codec_matches_reference_vectors():
    assert p.encode(1, p.PING).hex(" ") == "ff ff fd 00 01 03 00 01 19 4e"
    assert p.encode(1, p.READ, bytes([0x84, 0, 4, 0])).hex(" ") == \
        "ff ff fd 00 01 07 00 02 84 00 04 00 1d 15"
    assert p.encode_status(1, 0, (166).to_bytes(4, "little")).hex(" ") == \
        "ff ff fd 00 01 08 00 55 00 a6 00 00 00 8c c0"
    assert p.encode(0xFE, p.SYNC_READ, bytes([0x84, 0, 4, 0, 1, 2])).hex(" ") == \
        "ff ff fd 00 fe 09 00 82 84 00 04 00 01 02 ce fa"


def test_stuffing_round_trip_and_parser_resync():
    pk = p.encode(3, p.WRITE, b"\x74\x00\xff\xff\xfd\x07")
    assert b"\xff\xff\xfd\xfd" in pk
    parser = p.PacketParser()
    got = parser.feed(b"\x13\x37\xff" + pk[:5]) + parser.feed(pk[5:] + p.encode(4, p.PING))
    assert [g[0] for g in got] == [p.Packet(3, p.WRITE, b"\x74\x00\xff\xff\xfd\x07"),
                                   p.Packet(4, p.PING, b"")]
    bad = bytearray(p.encode(1, p.PING))
    bad[-1] ^= 1
    assert parser.feed(bytes(bad))[0][0] is None


def test_ping_broadcast_ping_and_models(bus_factory):
    _, port, ph = bus_factory(3)
    assert ph.ping(port, 2) == (1060, sdk.COMM_SUCCESS, 0)
    assert ph.ping(port, 9)[1] == sdk.COMM_RX_TIMEOUT
    found, result = ph.broadcastPing(port)
    assert result == sdk.COMM_SUCCESS and sorted(found) == [1, 2, 3]
    assert found[1][0] == 1060
    _, port2, ph2 = bus_factory(1, model=XM430_W350)
    assert ph2.ping(port2, 1)[0] == 1020


def test_read_write_1_2_4_bytes(bus_factory):
    _chain, port, ph = bus_factory(1)
    assert ph.write1ByteTxRx(port, 1, ADDR["led"], 1) == (sdk.COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 1, ADDR["led"]) == (1, sdk.COMM_SUCCESS, 0)
    assert ph.write2ByteTxRx(port, 1, ADDR["position_p_gain"], 900)[0] == sdk.COMM_SUCCESS
    assert ph.read2ByteTxRx(port, 1, ADDR["position_p_gain"])[0] == 900
    assert ph.write4ByteTxRx(port, 1, ADDR["profile_velocity"], 120)[0] == sdk.COMM_SUCCESS
    assert ph.read4ByteTxRx(port, 1, ADDR["profile_velocity"])[0] == 120
    assert ph.read2ByteTxRx(port, 1, ADDR["model_number"])[0] == 1060


def test_goal_position_moves_present_position(bus_factory):
    _chain, port, ph = bus_factory(1)
    ph.write1ByteTxRx(port, 1, ADDR["torque_enable"], 1)
    ph.write4ByteTxRx(port, 1, ADDR["goal_position"], 2600)
    assert wait_until(lambda: abs(ph.read4ByteTxRx(port, 1, ADDR["present_position"])[0]
                                  - 2600) <= 2)
    assert ph.read1ByteTxRx(port, 1, ADDR["moving"])[0] == 0


def test_group_sync_and_bulk_read_write(bus_factory):
    _chain, port, ph = bus_factory(3)
    for i in (1, 2, 3):
        ph.write1ByteTxRx(port, i, ADDR["torque_enable"], 1)
    w = sdk.GroupSyncWrite(port, ph, ADDR["goal_position"], 4)
    for i in (1, 2, 3):
        w.addParam(i, (2048 + 100 * i).to_bytes(4, "little"))
    assert w.txPacket() == sdk.COMM_SUCCESS
    r = sdk.GroupSyncRead(port, ph, ADDR["present_load"], 10)  # load, velocity, position
    for i in (1, 2, 3):
        r.addParam(i)

    def positions():
        assert r.txRxPacket() == sdk.COMM_SUCCESS
        return [r.getData(i, ADDR["present_position"], 4) for i in (1, 2, 3)]

    assert wait_until(lambda: positions() == [2148, 2248, 2348])
    assert r.fastSyncRead() == sdk.COMM_SUCCESS
    assert r.getData(3, ADDR["present_position"], 4) == 2348
    bw = sdk.GroupBulkWrite(port, ph)
    bw.addParam(1, ADDR["led"], 1, [1])
    bw.addParam(2, ADDR["goal_position"], 4, list((2000).to_bytes(4, "little")))
    assert bw.txPacket() == sdk.COMM_SUCCESS
    br = sdk.GroupBulkRead(port, ph)
    br.addParam(1, ADDR["led"], 1)
    br.addParam(2, ADDR["goal_position"], 4)
    assert br.txRxPacket() == sdk.COMM_SUCCESS
    assert br.getData(1, ADDR["led"], 1) == 1 and br.getData(2, ADDR["goal_position"], 4) == 2000
    assert br.fastBulkRead() == sdk.COMM_SUCCESS
    assert br.getData(2, ADDR["goal_position"], 4) == 2000


def test_reg_write_and_action(bus_factory):
    _chain, port, ph = bus_factory(2)
    assert ph.regWriteTxRx(port, 1, ADDR["led"], 1, [1])[0] == sdk.COMM_SUCCESS
    assert ph.read1ByteTxRx(port, 1, ADDR["registered_instruction"])[0] == 1
    assert ph.read1ByteTxRx(port, 1, ADDR["led"])[0] == 0
    ph.action(port, sdk.BROADCAST_ID)
    assert wait_until(lambda: ph.read1ByteTxRx(port, 1, ADDR["led"])[0] == 1)


def test_eeprom_readonly_range_and_length_rules(bus_factory):
    _chain, port, ph = bus_factory(1)
    assert ph.write1ByteTxRx(port, 1, ADDR["operating_mode"], 4)[1] == 0  # torque off: ok
    assert ph.write1ByteTxRx(port, 1, ADDR["operating_mode"], 2)[1] == p.ERR_DATA_RANGE
    ph.write1ByteTxRx(port, 1, ADDR["torque_enable"], 1)
    assert ph.write1ByteTxRx(port, 1, ADDR["operating_mode"], 3)[1] == p.ERR_ACCESS
    assert ph.write2ByteTxRx(port, 1, ADDR["present_position"], 5)[1] == p.ERR_DATA_LENGTH
    assert ph.write4ByteTxRx(port, 1, ADDR["present_position"], 5)[1] == p.ERR_ACCESS
    assert ph.write1ByteTxRx(port, 1, ADDR["led"], 7)[1] == p.ERR_DATA_RANGE
    assert ph.read1ByteTxRx(port, 1, ADDR["operating_mode"])[0] == 4  # refused: unchanged


def test_return_delay_and_status_return_level(bus_factory):
    _chain, port, ph = bus_factory(1)
    ph.write1ByteTxRx(port, 1, ADDR["status_return_level"], 0)
    assert ph.read1ByteTxRx(port, 1, ADDR["led"])[1] == sdk.COMM_RX_TIMEOUT  # no reply
    assert ph.ping(port, 1)[1] == sdk.COMM_SUCCESS  # ping still answered
    ph.write1ByteTxOnly(port, 1, ADDR["status_return_level"], 1)  # level 0: no reply
    assert ph.read1ByteTxRx(port, 1, ADDR["status_return_level"])[0] == 1
    assert ph.write1ByteTxRx(port, 1, ADDR["led"], 1)[0] == sdk.COMM_RX_TIMEOUT
    ph.write1ByteTxOnly(port, 1, ADDR["status_return_level"], 2)  # level 1: no reply
    ph.write1ByteTxRx(port, 1, ADDR["return_delay_time"], 250)  # 500 µs
    t = time.perf_counter()
    ph.ping(port, 1)
    assert time.perf_counter() - t >= 0.0005


def test_homing_offset_drive_mode_and_position_limits(bus_factory):
    chain, port, ph = bus_factory(1)
    ph.write4ByteTxRx(port, 1, ADDR["homing_offset"], 100)
    assert wait_until(lambda: ph.read4ByteTxRx(port, 1, ADDR["present_position"])[0] == 2148)
    ph.write1ByteTxRx(port, 1, ADDR["drive_mode"], 1)  # reverse: 2048 stays 2048 (+ offset)
    assert ph.read4ByteTxRx(port, 1, ADDR["present_position"])[0] == 2148
    ph.write4ByteTxRx(port, 1, ADDR["homing_offset"], 0)
    ph.write4ByteTxRx(port, 1, ADDR["max_position_limit"], 2500)
    ph.write4ByteTxRx(port, 1, ADDR["min_position_limit"], 1500)
    ph.write1ByteTxRx(port, 1, ADDR["torque_enable"], 1)
    # Beyond the limits is a Data Range Error (the e-Manual's range for the item) …
    assert ph.write4ByteTxRx(port, 1, ADDR["goal_position"], 3500)[1] & 0x7F == \
        p.ERR_DATA_RANGE
    assert ph.read4ByteTxRx(port, 1, ADDR["goal_position"])[0] != 3500
    ph.write4ByteTxRx(port, 1, ADDR["goal_position"], 2500)  # … the limit itself is fine
    assert wait_until(lambda: ph.read4ByteTxRx(port, 1, ADDR["present_position"])[0] == 2500)
    shaft = chain.servos[0].plant.read(0).position  # reverse mode: the shaft went the other way
    assert shaft == pytest.approx(4096 - 2500, abs=1)


def test_hardware_error_alert_torque_cut_and_reboot(bus_factory):
    _chain, port, ph = bus_factory(1, faults="overload=3@1")
    ph.write1ByteTxRx(port, 1, ADDR["torque_enable"], 1)
    ph.ping(port, 1)
    ph.read1ByteTxRx(port, 1, ADDR["torque_enable"])  # the 4th packet trips the error
    value, _result, error = ph.read1ByteTxRx(port, 1, ADDR["hardware_error_status"])
    assert error & sdk.ERRBIT_ALERT and value & (1 << 5)
    assert ph.read1ByteTxRx(port, 1, ADDR["torque_enable"])[0] == 0
    assert ph.write1ByteTxRx(port, 1, ADDR["torque_enable"], 1)[1] & 0x7F == p.ERR_RESULT_FAIL
    assert ph.reboot(port, 1)[0] == sdk.COMM_SUCCESS
    value, _, error = ph.read1ByteTxRx(port, 1, ADDR["hardware_error_status"])
    assert value == 0 and not error & sdk.ERRBIT_ALERT


def test_reboot_restores_ram_and_factory_reset(bus_factory):
    _chain, port, ph = bus_factory(2)
    ph.write1ByteTxRx(port, 2, ADDR["led"], 1)
    ph.write4ByteTxRx(port, 2, ADDR["homing_offset"], 77)
    ph.reboot(port, 2)
    assert wait_until(lambda: ph.ping(port, 2)[1] == sdk.COMM_SUCCESS, 5)  # after its boot
    assert ph.read1ByteTxRx(port, 2, ADDR["led"])[0] == 0
    assert ph.read4ByteTxRx(port, 2, ADDR["homing_offset"])[0] == 77  # EEPROM kept
    assert ph.factoryReset(port, 2, 0x02)[0] == sdk.COMM_SUCCESS
    assert ph.read4ByteTxRx(port, 2, ADDR["homing_offset"])[0] == 0
    assert ph.ping(port, 2)[1] == sdk.COMM_SUCCESS  # ID kept with option 0x02
    ph.factoryReset(port, 2, 0xFF)
    assert ph.ping(port, 2)[1] == sdk.COMM_RX_TIMEOUT  # now ID 1 (a duplicate!)


def test_bus_watchdog_stops_a_servo_whose_host_goes_quiet(bus_factory):
    chain, port, ph = bus_factory(1)
    ph.write1ByteTxRx(port, 1, ADDR["torque_enable"], 1)
    ph.write1ByteTxRx(port, 1, ADDR["bus_watchdog"], 5)  # 100 ms
    ph.write4ByteTxRx(port, 1, ADDR["goal_position"], 3800)
    servo = chain.servos[0]
    assert wait_until(lambda: servo.get("bus_watchdog") == 0xFF, timeout=2.0)
    stopped = servo.plant.read(0).position
    assert 2048 < stopped < 3790  # stopped on its way

    def goal_error(ticks: int) -> int:
        """The servo's error byte for a goal write; a reply lost to a loaded host (result
        not COMM_SUCCESS, error byte 0) is asked again, not read as "no error"."""
        for _ in range(5):
            result, error = ph.write4ByteTxRx(port, 1, ADDR["goal_position"], ticks)
            if result == sdk.COMM_SUCCESS:
                return error
        raise AssertionError("no reply to a goal write in 5 tries")

    assert goal_error(3000) == p.ERR_DATA_RANGE
    ph.write1ByteTxRx(port, 1, ADDR["bus_watchdog"], 0)
    assert goal_error(3000) == 0


@pytest.mark.parametrize("faults, expected", [
    ("drop@1", sdk.COMM_RX_TIMEOUT),
    ("crc@1", sdk.COMM_RX_CORRUPT),
    ("delay=400@1", sdk.COMM_RX_TIMEOUT),  # patient_port waits ~202 ms
    ("silent@1", sdk.COMM_RX_TIMEOUT),
])
def test_each_fault_as_the_sdk_reports_it(bus_factory, faults, expected):
    _, port, ph = bus_factory(2, faults=faults)
    assert ph.read4ByteTxRx(port, 1, ADDR["present_position"])[1] == expected
    assert ph.read4ByteTxRx(port, 2, ADDR["present_position"])[1] == sdk.COMM_SUCCESS


def test_garbage_on_the_line_is_skipped_by_the_sdk(bus_factory):
    _, port, ph = bus_factory(1, faults="garbage=20@1")
    value, result, _ = ph.read4ByteTxRx(port, 1, ADDR["present_position"])
    assert result == sdk.COMM_SUCCESS and value == 2048


@pytest.mark.parametrize("kind, bit", [("overheating", 2), ("voltage", 0)])
def test_hardware_error_kinds(bus_factory, kind, bit):
    _, port, ph = bus_factory(1, faults=f"{kind}@1")
    value, _, error = ph.read1ByteTxRx(port, 1, ADDR["hardware_error_status"])
    assert value == 1 << bit and error & sdk.ERRBIT_ALERT


def test_fault_rate_is_honoured():
    inj = FaultInjector(parse_faults("drop:0.25@1"), seed=3)
    drops = sum(inj.reply_fault(1) is not None for _ in range(4000))
    assert drops / 4000 == pytest.approx(0.25, abs=0.03)
    assert inj.reply_fault(2) is None


def test_bad_fault_spec_is_one_clear_error():
    from controller.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown fault 'melt'"):
        parse_faults("melt@1")
    with pytest.raises(ConfigError, match="KIND"):
        parse_faults("drop:often")


# -- firmware behaviours from the e-Manual (issue 17, in part) ---------------------------
def test_bus_watchdog_as_the_emanual_describes(bus_factory):
    chain, port, ph = bus_factory(2)
    a = ADDR
    for i in (1, 2):
        ph.write4ByteTxRx(port, i, a["profile_velocity"], 100)
        # 25 × 20 ms = 500 ms: a test or servo thread paused on a busy machine must not
        # be what trips it
        ph.write1ByteTxRx(port, i, a["bus_watchdog"], 25)
    # Torque off: the watchdog does not watch.
    t0 = chain.clock()
    assert wait_until(lambda: chain.tick() - t0 > 0.7, 5)
    assert ph.read1ByteTxRx(port, 1, a["bus_watchdog"])[0] == 25
    ph.write1ByteTxRx(port, 1, a["torque_enable"], 1)
    ph.write1ByteTxRx(port, 2, a["torque_enable"], 1)
    # Packets to servo 2 alone keep servo 1's watchdog fed: every servo hears every packet.
    end = time.monotonic() + 1.2
    while time.monotonic() < end:
        ph.ping(port, 2)
    assert ph.read1ByteTxRx(port, 1, a["bus_watchdog"])[0] == 25
    # Silence: it trips (−1), the servo holds with torque on, the profiles become 0 …
    t0 = chain.clock()
    assert wait_until(lambda: chain.tick() - t0 > 0.7, 5)
    s1 = chain.servos[0]
    assert s1.get("bus_watchdog") == 0xFF and s1.torque_on
    assert s1.get("profile_velocity") == 0 and s1.get("profile_acceleration") == 0
    # … and goals are refused until Bus Watchdog is set to 0.
    _, err = ph.write4ByteTxRx(port, 1, a["goal_position"], 2100)
    assert err & 0x7F == p.ERR_DATA_RANGE
    ph.write1ByteTxRx(port, 1, a["bus_watchdog"], 0)
    _, err = ph.write4ByteTxRx(port, 1, a["goal_position"], 2100)
    assert err == 0


def test_status_return_level_0_answers_ping_only_also_to_sync_read(bus_factory):
    _chain, port, ph = bus_factory(2)
    ph.write1ByteTxRx(port, 2, ADDR["status_return_level"], 0)
    assert ph.ping(port, 2)[1] == sdk.COMM_SUCCESS
    reader = sdk.GroupSyncRead(port, ph, ADDR["present_position"], 4)
    reader.addParam(2)
    assert reader.txRxPacket() != sdk.COMM_SUCCESS  # no status packet comes back
    reader = sdk.GroupSyncRead(port, ph, ADDR["present_position"], 4)
    reader.addParam(1)
    assert reader.txRxPacket() == sdk.COMM_SUCCESS


def test_realtime_tick_counts_milliseconds_and_restarts_on_reboot(bus_factory):
    chain, port, ph = bus_factory(1)
    first = ph.read2ByteTxRx(port, 1, ADDR["realtime_tick"])[0]
    t0 = chain.clock()
    assert wait_until(lambda: chain.tick() - t0 > 0.25, 5)
    second = ph.read2ByteTxRx(port, 1, ADDR["realtime_tick"])[0]
    assert 200 <= (second - first) % 32768 <= 2000
    rebooted = chain.clock()
    ph.reboot(port, 1)
    assert ph.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT  # booting: it answers nothing yet
    assert wait_until(lambda: ph.ping(port, 1)[1] == sdk.COMM_SUCCESS, 5)
    since = ph.read2ByteTxRx(port, 1, ADDR["realtime_tick"])[0]
    assert since <= (chain.clock() - rebooted) * 1000 + 20  # counting from the reboot


def test_moving_status_reports_profile_and_in_position(bus_factory):
    _chain, port, ph = bus_factory(1)
    a = ADDR
    assert ph.read1ByteTxRx(port, 1, a["moving_status"])[0] >> 4 == 0b00  # step
    ph.write4ByteTxRx(port, 1, a["profile_velocity"], 50)
    assert ph.read1ByteTxRx(port, 1, a["moving_status"])[0] >> 4 == 0b01  # rectangular
    ph.write4ByteTxRx(port, 1, a["profile_acceleration"], 20)
    assert ph.read1ByteTxRx(port, 1, a["moving_status"])[0] >> 4 == 0b11  # trapezoidal
    ph.write1ByteTxRx(port, 1, a["torque_enable"], 1)
    ph.write4ByteTxRx(port, 1, a["goal_position"], 3000)  # 1.2 s: longer than a pause
    assert ph.read1ByteTxRx(port, 1, a["moving_status"])[0] & 0x01 == 0  # on its way
    assert wait_until(lambda: ph.read1ByteTxRx(port, 1, a["moving_status"])[0] & 0x01, 10)


def test_indirect_addresses_as_in_the_emanual_examples(bus_factory):
    """e-Manual: LED(65) on Indirect Data 1(224); Goal Position(116) on Indirect Data 2–5;
    Present Position(132) read back through slots 29–32 (578/634)."""
    chain, port, ph = bus_factory(1)
    s = chain.servos[0]
    assert ph.read2ByteTxRx(port, 1, 168)[0] == 224  # slot 1 starts on its own data byte
    assert ph.write2ByteTxRx(port, 1, 168, 65)[1] == 0
    assert ph.write1ByteTxRx(port, 1, 224, 1)[1] == 0
    assert s.get("led") == 1
    for k in range(4):
        assert ph.write2ByteTxRx(port, 1, 170 + 2 * k, 116 + k)[1] == 0
    ph.write1ByteTxRx(port, 1, ADDR["torque_enable"], 1)
    assert ph.write4ByteTxRx(port, 1, 225, 1024)[1] == 0
    assert s.get("goal_position") == 1024
    for k in range(4):
        ph.write2ByteTxRx(port, 1, 578 + 2 * k, 132 + k)
    assert ph.read4ByteTxRx(port, 1, 634)[0] == s.get("present_position")
    # The mapped item's rules hold: Present Position is read-only, EEPROM cannot be mapped.
    assert ph.write4ByteTxRx(port, 1, 634, 5)[1] & 0x7F == p.ERR_ACCESS
    assert ph.write2ByteTxRx(port, 1, 178, 11)[1] & 0x7F == p.ERR_DATA_RANGE


def test_command_rules_pwm_and_current_limits_and_an_operating_mode_change(bus_factory):
    chain, port, ph = bus_factory(1, model=XM430_W350)
    s, a = chain.servos[0], {n: it.address for n, it in XM430_W350.items.items()}
    assert s.get("goal_pwm") == s.get("pwm_limit") == 885
    ph.write2ByteTxRx(port, 1, a["pwm_limit"], 500)
    assert ph.write2ByteTxRx(port, 1, a["goal_pwm"], 600)[1] & 0x7F == p.ERR_DATA_RANGE
    ph.write2ByteTxRx(port, 1, a["current_limit"], 300)
    assert ph.write2ByteTxRx(port, 1, a["goal_current"], 400)[1] & 0x7F == p.ERR_DATA_RANGE
    assert ph.write2ByteTxRx(port, 1, a["goal_current"], 300)[1] == 0
    ph.write2ByteTxRx(port, 1, a["position_p_gain"], 1234)
    ph.write4ByteTxRx(port, 1, a["profile_velocity"], 77)
    assert ph.write1ByteTxRx(port, 1, a["operating_mode"], 0)[1] == 0  # XM: current control
    assert s.get("position_p_gain") == 800 and s.get("profile_velocity") == 0
    assert s.get("goal_pwm") == 500  # Goal PWM goes back to PWM Limit


def test_clear_action_factory_reset_and_undefined_addresses(bus_factory):
    chain, port, ph = bus_factory(2)
    a, s = ADDR, chain.servos[0]
    # Clear (0x01 + its key): multi-turn Present Position back within one turn, stopped only.
    ph.write1ByteTxRx(port, 1, a["operating_mode"], 4)  # extended position
    ph.write1ByteTxRx(port, 1, a["torque_enable"], 1)
    ph.write4ByteTxRx(port, 1, a["goal_position"], 9829)
    assert wait_until(lambda: ph.read4ByteTxRx(port, 1, a["present_position"])[0] == 9829, 30)
    assert wait_until(lambda: not ph.read1ByteTxRx(port, 1, a["moving"])[0], 10)
    assert ph.clearMultiTurn(port, 1)[1] == 0
    assert ph.read4ByteTxRx(port, 1, a["present_position"])[0] == 9829 % 4096
    # Action with nothing registered is an Instruction Error (e-Manual, Protocol 2.0).
    (reply,) = chain.handle(p.Packet(1, p.ACTION, b""))  # the SDK's action() drops ERR
    assert reply.data[8] & 0x7F == p.ERR_INSTRUCTION
    # Writing an address no item holds is an Access Error.
    assert ph.write1ByteTxRx(port, 1, 15, 1)[1] & 0x7F == p.ERR_ACCESS
    # A broadcast Factory Reset 0xFF is ignored; 0x02 by broadcast resets every servo.
    ph.write1ByteTxRx(port, 1, a["torque_enable"], 0)
    for i in (1, 2):
        ph.write1ByteTxRx(port, i, a["return_delay_time"], 7)
    ph.factoryReset(port, sdk.BROADCAST_ID, 0xFF)  # a broadcast gets no reply: ping after it
    ph.ping(port, 1)
    assert all(t.get("return_delay_time") == 7 for t in chain.servos)
    ph.factoryReset(port, sdk.BROADCAST_ID, 0x02)
    assert wait_until(lambda: all(t.get("return_delay_time") == 250 for t in chain.servos))
    assert [t.dxl_id for t in chain.servos] == [1, 2] and s.get("operating_mode") == 3


def test_protocol_type_1_leaves_the_protocol_2_bus(bus_factory):
    chain, port, ph = bus_factory(2)
    assert ph.write1ByteTxRx(port, 2, ADDR["protocol_type"], 1)[0] == sdk.COMM_SUCCESS
    assert ph.ping(port, 2)[1] == sdk.COMM_RX_TIMEOUT  # it now speaks Protocol 1.0 only
    assert ph.ping(port, 1)[1] == sdk.COMM_SUCCESS
    assert chain.servos[1].get("protocol_type") == 1


def test_secondary_id_as_in_the_emanual_example(bus_factory):
    chain, port, ph = bus_factory(3)
    a = ADDR
    for i in (1, 2, 3):
        ph.write1ByteTxRx(port, i, a["secondary_id"], 5)
    assert ph.write1ByteTxRx(port, 1, a["led"], 1) == (sdk.COMM_SUCCESS, 0)
    assert [s.get("led") for s in chain.servos] == [1, 0, 0]
    # To the Secondary ID: all three act, none answers (no servo has ID 5).
    assert ph.write1ByteTxRx(port, 5, a["led"], 1)[0] == sdk.COMM_RX_TIMEOUT
    assert [s.get("led") for s in chain.servos] == [1, 1, 1]
    # EEPROM cannot be written through a Secondary ID.
    ph.write1ByteTxRx(port, 5, a["return_delay_time"], 9)
    assert all(s.get("return_delay_time") == 0 for s in chain.servos)


def _stepped_servo():
    """One servo on a chain whose clock the test moves (no wall clock involved)."""
    now = [0.0]
    chain = VirtualChain({1: XL430_W250}, KinematicServoPlant(0.0), clock=lambda: now[0])
    s = chain.servos[0]
    s.write(ADDR["torque_enable"], b"\x01")

    def at(t: float) -> float:
        now[0] = t
        chain.tick()
        return s.get("present_position")
    return s, at


def test_profile_acceleration_ramps_the_speed_up():
    s, at = _stepped_servo()
    s.write(ADDR["profile_acceleration"], (10).to_bytes(4, "little"))  # 2146 rev/min²
    s.write(ADDR["goal_position"], (4000).to_bytes(4, "little"))
    # a = 10 × 214.577 rev/min² = 0.596 rev/s² = 2441 ticks/s²: after 0.1 s, 12 ticks
    assert at(0.1) - 2048 == pytest.approx(0.5 * 2441 * 0.1 ** 2, rel=0.2)
    assert at(0.2) - 2048 == pytest.approx(0.5 * 2441 * 0.2 ** 2, rel=0.2)


def test_time_based_profile_takes_the_time_it_is_given():
    s, at = _stepped_servo()
    s.write(ADDR["torque_enable"], b"\x00")
    s.write(ADDR["drive_mode"], bytes([0x04]))  # time-based
    s.write(ADDR["torque_enable"], b"\x01")
    s.write(ADDR["profile_velocity"], (1000).to_bytes(4, "little"))  # the move: 1 s
    s.write(ADDR["profile_acceleration"], (200).to_bytes(4, "little"))  # ramps: 0.2 s
    s.write(ADDR["goal_position"], (3048).to_bytes(4, "little"))  # 1000 ticks away
    assert at(0.5) - 2048 == pytest.approx(500, abs=80)  # half way at half time
    assert at(1.2) == pytest.approx(3048, abs=5)


def test_present_pwm_trajectories_homing_validity_and_startup_torque(bus_factory):
    chain, port, ph = bus_factory(1)
    a, s = ADDR, chain.servos[0]
    assert ph.read2ByteTxRx(port, 1, a["present_pwm"])[0] == 0  # torque off: no drive
    ph.write1ByteTxRx(port, 1, a["torque_enable"], 1)
    ph.write4ByteTxRx(port, 1, a["goal_position"], 3500)
    assert wait_until(lambda: ph.read1ByteTxRx(port, 1, a["moving"])[0], 5)
    pwm = ph.read2ByteTxRx(port, 1, a["present_pwm"])[0]
    assert 0 < pwm <= 885  # driving towards the goal
    assert ph.read4ByteTxRx(port, 1, a["position_trajectory"])[0] == pytest.approx(
        s.get("present_position"), abs=50)
    # Position Control Mode ignores a Homing Offset beyond ±1,024 (e-Manual).
    ph.write1ByteTxRx(port, 1, a["torque_enable"], 0)

    def present() -> int:
        return ph.read4ByteTxRx(port, 1, a["present_position"])[0]

    before = present()
    ph.write4ByteTxRx(port, 1, a["homing_offset"], 2000)
    assert abs(present() - before) < 50
    ph.write4ByteTxRx(port, 1, a["homing_offset"], 500)
    assert present() == pytest.approx((before + 500) % 4096, abs=50)
    # Startup Configuration bit 0: torque on after a reboot.
    ph.write1ByteTxRx(port, 1, a["startup_configuration"], 1)
    ph.reboot(port, 1)
    assert wait_until(lambda: ph.ping(port, 1)[1] == sdk.COMM_SUCCESS, 5)
    assert ph.read1ByteTxRx(port, 1, a["torque_enable"])[0] == 1

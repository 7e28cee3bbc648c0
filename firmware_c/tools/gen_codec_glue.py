"""Write the C glue between the generated codecs and the native library's test entry points.

Build step of ``firmware_c/Makefile`` (``$(BUILD)/gen/codec_glue.c``). The codecs
themselves are generated, never written by hand: the MAVLink C library by pymavlink's
mavgen (C, MAVLink 2, common dialect) and the CAN pack/unpack code by
``cantools generate_c_source protocols/tasr.dbc``. This script only emits, from the same
sources of truth (the DBC and ``protocols.mavlink_codec.LINK_MESSAGES``), one dispatch
function per codec so that a test can drive every message through the generated code:

``tasr_glue_can_pack(frame_id, raw[], dst, size)`` / ``tasr_glue_can_unpack(...)``
    the raw signal values in the DBC's signal order ↔ the frame's bytes;
``tasr_glue_mavlink_encode(msgid, payload, len, sysid, compid, seq, key, link_id,
timestamp, out)``
    the message's C struct (its first ``_LEN`` bytes are the wire-order payload; mavgen
    packs a struct where an extension field would be misaligned) → ``_encode_chan`` →
    ``mavlink_msg_to_send_buffer``: the whole frame, signed with the 32-byte ``key`` (the
    library's SHA-256 signing) unless ``key`` is NULL;
``tasr_glue_mavlink_decode(frame, len, &msgid, payload)``
    ``mavlink_parse_char`` over a frame, then ``_decode`` into the struct.

and, for the firmware app's CAN glue (``firmware_c/include/tasr/can_glue.h`` declares them):

``tasr_glue_can_layouts[]``
    per DBC message: frame id, DLC, E2E data id, cycle time, payload signal count, the
    SecOC attributes (the DBC attributes cantools does not turn into code);
``tasr_glue_can_pack_payload`` / ``tasr_glue_can_unpack_payload``
    the payload signals (DBC order, E2E CRC and counter apart) through the generated
    pack/unpack, the counter set and the CRC byte left 0;
``tasr_glue_can_first_out_of_range(frame_id, raw)``
    the first payload signal the generated ``*_is_in_range`` refuses, or −1.

Usage: ``python gen_codec_glue.py OUT.c``
"""

from __future__ import annotations

import sys
from pathlib import Path

from cantools.database.can.c_source import camel_to_snake_case

from protocols.can_codec import COUNTER_SIGNAL, CRC_SIGNAL, load_cantools_database, load_database
from protocols.mavlink_codec import LINK_MESSAGES

CAN_DB_NAME = "tasr_can"  # --database-name of cantools generate_c_source


def _mavlink_names() -> list[str]:
    """Lower-case MAVLink names of every message on the link, each once, sorted."""
    names = {rec.MAV_CLASS.msgname.lower() for recs in LINK_MESSAGES.values() for rec in recs}
    return sorted(names)


def _can_part() -> list[str]:
    db = load_cantools_database()
    pack = [
        "int tasr_glue_can_pack(uint32_t frame_id, const int64_t *raw, uint8_t *dst, size_t size)",
        "{",
        "    switch (frame_id) {",
    ]
    unpack = [
        "int tasr_glue_can_unpack(uint32_t frame_id, const uint8_t *src, size_t size, "
        "int64_t *raw)",
        "{",
        "    switch (frame_id) {",
    ]
    ids = []
    for msg in sorted(db.messages, key=lambda m: m.frame_id):
        name = f"{CAN_DB_NAME}_{camel_to_snake_case(msg.name)}"
        sigs = [camel_to_snake_case(s.name) for s in msg.signals]
        ids.append(str(msg.frame_id))
        pack += [f"    case {msg.frame_id}u: {{", f"        struct {name}_t m;"]
        pack += [f"        m.{s} = raw[{i}];" for i, s in enumerate(sigs)]
        pack += [f"        return {name}_pack(dst, &m, size);", "    }"]
        unpack += [f"    case {msg.frame_id}u: {{", f"        struct {name}_t m;"]
        unpack += [f"        int rc = {name}_unpack(&m, src, size);"]
        unpack += [f"        raw[{i}] = m.{s};" for i, s in enumerate(sigs)]
        unpack += ["        return rc;", "    }"]
    tail = ["    default:", "        return -1;", "    }", "}", ""]
    table = [
        f"const uint32_t tasr_glue_can_ids[] = {{{', '.join(ids)}}};",
        f"const int tasr_glue_can_n_ids = {len(ids)};",
        "",
    ]
    return pack + tail + unpack + tail + table


def _can_app_part() -> list[str]:
    """The layout table and the payload-only dispatchers of the app's CAN glue."""
    db = load_cantools_database()
    layouts = load_database().by_id
    rows = []
    pack = [
        "int tasr_glue_can_pack_payload(uint32_t frame_id, uint8_t counter, const int64_t *raw,",
        "                               uint8_t *dst, size_t size)",
        "{",
        "    switch (frame_id) {",
    ]
    unpack = [
        "int tasr_glue_can_unpack_payload(uint32_t frame_id, const uint8_t *src, size_t size,",
        "                                 int64_t *raw)",
        "{",
        "    switch (frame_id) {",
    ]
    rng = [
        "int tasr_glue_can_first_out_of_range(uint32_t frame_id, const int64_t *raw)",
        "{",
        "    switch (frame_id) {",
    ]
    for msg in sorted(db.messages, key=lambda m: m.frame_id):
        lay = layouts[msg.frame_id]
        name = f"{CAN_DB_NAME}_{camel_to_snake_case(msg.name)}"
        payload = [s for s in msg.signals if s.name not in (CRC_SIGNAL, COUNTER_SIGNAL)]
        sigs = [camel_to_snake_case(s.name) for s in payload]
        crc, ctr = camel_to_snake_case(CRC_SIGNAL), camel_to_snake_case(COUNTER_SIGNAL)
        rows.append(
            f"    {{{msg.frame_id}u, {lay.dlc}u, {lay.data_id}u, {lay.cycle_time_ms}u, "
            f"{len(payload)}, {lay.authenticator}u, {lay.secoc_data_id}u, {lay.secoc_key_id}u}},"
        )
        pack += [f"    case {msg.frame_id}u: {{", f"        struct {name}_t m;"]
        pack += [f"        m.{crc} = 0;", f"        m.{ctr} = counter;"]
        pack += [f"        m.{s} = raw[{i}];" for i, s in enumerate(sigs)]
        pack += [f"        return {name}_pack(dst, &m, size);", "    }"]
        unpack += [f"    case {msg.frame_id}u: {{", f"        struct {name}_t m;"]
        unpack += [
            f"        if ({name}_unpack(&m, src, size) < 0) {{",
            "            return -1;",
            "        }",
        ]
        unpack += [f"        raw[{i}] = m.{s};" for i, s in enumerate(sigs)]
        unpack += [f"        return {len(sigs)};", "    }"]
        rng += [f"    case {msg.frame_id}u:"]
        rng += [
            f"        if (!{name}_{s}_is_in_range(raw[{i}])) {{\n"
            f"            return {i};\n"
            "        }"
            for i, s in enumerate(sigs)
        ]
        rng += ["        return -1;"]
    tail = ["    default:", "        return -1;", "    }", "}", ""]
    table = [
        "const tasr_glue_can_layout_t tasr_glue_can_layouts[] = {",
        *rows,
        "};",
        f"const int tasr_glue_can_n_layouts = {len(rows)};",
        "",
    ]
    return table + pack + tail + unpack + tail + rng + tail


def _mavlink_part() -> list[str]:
    names = _mavlink_names()
    enc = [
        "int tasr_glue_mavlink_encode(uint32_t msgid, const uint8_t *payload, size_t len,",
        "                             uint8_t sysid, uint8_t compid, uint8_t seq,",
        "                             const uint8_t *key, uint8_t link_id, uint64_t timestamp,",
        "                             uint8_t *out)",
        "{",
        "    mavlink_message_t msg;",
        "    mavlink_signing_t signing;",
        "    mavlink_status_t *status = mavlink_get_channel_status(MAVLINK_COMM_0);",
        "    status->current_tx_seq = seq;",
        "    status->signing = NULL;",
        "    if (key != NULL) {",
        "        memset(&signing, 0, sizeof signing);",
        "        signing.flags = MAVLINK_SIGNING_FLAG_SIGN_OUTGOING;",
        "        signing.link_id = link_id;",
        "        signing.timestamp = timestamp;",
        "        memcpy(signing.secret_key, key, sizeof signing.secret_key);",
        "        status->signing = &signing;",
        "    }",
        "    switch (msgid) {",
    ]
    dec = [
        "int tasr_glue_mavlink_decode(const uint8_t *frame, size_t len, uint32_t *msgid,",
        "                             uint8_t *payload)",
        "{",
        "    mavlink_message_t msg;",
        "    mavlink_status_t status;",
        "    int done = 0;",
        "    for (size_t i = 0; i < len && !done; i++) {",
        "        done = mavlink_parse_char(MAVLINK_COMM_1, frame[i], &msg, &status);",
        "    }",
        "    if (!done) {",
        "        return -1;",
        "    }",
        "    *msgid = msg.msgid;",
        "    switch (msg.msgid) {",
    ]
    for n in names:
        up = n.upper()
        size = f"MAVLINK_MSG_ID_{up}_LEN"  # the payload's length: the struct's first bytes
        enc += [
            f"    case MAVLINK_MSG_ID_{up}: {{",
            f"        mavlink_{n}_t m;",
            "        memset(&m, 0, sizeof m);",
            f"        memcpy(&m, payload, len < {size} ? len : {size});",
            f"        mavlink_msg_{n}_encode_chan(sysid, compid, MAVLINK_COMM_0, &msg, &m);",
            "        break;",
            "    }",
        ]
        dec += [
            f"    case MAVLINK_MSG_ID_{up}: {{",
            f"        mavlink_{n}_t m;",
            f"        mavlink_msg_{n}_decode(&msg, &m);",
            f"        memcpy(payload, &m, {size});",
            f"        return {size};",
            "    }",
        ]
    enc += [
        "    default:",
        "        status->signing = NULL;",
        "        return -1;",
        "    }",
        "    status->signing = NULL;",
        "    return (int)mavlink_msg_to_send_buffer(out, &msg);",
        "}",
        "",
    ]
    dec += ["    default:", "        return -1;", "    }", "}", ""]
    return enc + dec


def render() -> str:
    """The C source of the glue."""
    head = [
        "/* Generated by firmware_c/tools/gen_codec_glue.py from protocols/tasr.dbc and",
        " * protocols.mavlink_codec.LINK_MESSAGES: do not edit. */",
        "#include <stddef.h>",
        "#include <stdint.h>",
        "#include <string.h>",
        "",
        '#include "common/mavlink.h"',
        f'#include "{CAN_DB_NAME}.h"',
        '#include "tasr/can_glue.h"',
        "",
    ]
    return "\n".join(head + _can_part() + _can_app_part() + _mavlink_part())


def main(argv: list[str]) -> int:
    """Write the glue to ``argv[1]``."""
    if len(argv) != 2:
        print("usage: gen_codec_glue.py OUT.c", file=sys.stderr)
        return 2
    Path(argv[1]).write_text(render(), encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))

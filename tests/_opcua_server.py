"""A simulated plant on an OPC UA server, for tests/test_opcua.py (run as a script).

It publishes a record's MVs and CVs sample after sample (``--every`` seconds apart, each
stamped with the sample's own time), keeps every value in an SQLite history the server
answers HistoryRead from, and notes in ``--state`` how many samples it has published: a
server started again with the same files goes on where the last one stopped, as a plant's
server does after a restart. It listens on 127.0.0.1 only and prints ``ready`` once up.

    python tests/_opcua_server.py --port 4840 --data rec.csv --history h.sql --state s.txt
"""

from __future__ import annotations

import argparse
import asyncio
import datetime as dt
import logging
from pathlib import Path

import pandas as pd
from asyncua import Server, ua
from asyncua.server.history_sql import HistorySQLite

NAMESPACE = "urn:mpmkit:test-plant"
#: Node id (in the namespace, index 2) of each column: R, S, XD, XB.
NODE_IDS = {"R": 1001, "S": 1002, "XD": 1003, "XB": 1004}
START = dt.datetime(2026, 3, 1, 6, 0, 0)  # naive UTC, as the SQLite history stores it


async def serve(args) -> None:
    data = pd.read_csv(args.data)
    server = Server()
    storage = HistorySQLite(str(args.history))
    server.iserver.history_manager.set_storage(storage)
    await server.init()
    server.set_endpoint(f"opc.tcp://127.0.0.1:{args.port}/mpmkit/")
    idx = await server.register_namespace(NAMESPACE)
    plant = await server.nodes.objects.add_object(idx, "Plant")
    nodes = {c: await plant.add_variable(ua.NodeId(i, idx), c, 0.0) for c, i in NODE_IDS.items()}
    await server.start()
    for node in nodes.values():
        await storage.new_historized_node(node.nodeid, period=None, count=0)
    state = Path(args.state)
    k = int(state.read_text()) if state.exists() else 0
    print("ready", flush=True)
    try:
        while k < len(data):
            stamp = START + dt.timedelta(minutes=float(data["time"].iloc[k]))
            for column, node in nodes.items():
                value = ua.Variant(float(data[column].iloc[k]), ua.VariantType.Double)
                dv = ua.DataValue(value, SourceTimestamp=stamp, ServerTimestamp=stamp)
                await storage.save_node_value(node.nodeid, dv)
                await node.write_value(dv)
            k += 1
            state.write_text(str(k))
            await asyncio.sleep(args.every)
        while True:
            await asyncio.sleep(3600)
    finally:
        await server.stop()


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--history", required=True)
    ap.add_argument("--state", required=True)
    ap.add_argument("--every", type=float, default=0.01)
    logging.basicConfig(level=logging.ERROR)
    asyncio.run(serve(ap.parse_args()))

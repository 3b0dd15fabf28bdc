"""Fan-out: bounded per-viewer queues, oldest dropped, never blocking the publisher."""

from __future__ import annotations

import asyncio
import json

from kneetrack.service.live.hub import LiveHub, Viewer


def test_full_queue_drops_oldest_and_reports_it():
    async def main():
        v = Viewer(maxsize=3)
        for i in range(5):
            v.put(str(i))
        first = await v.next_messages()
        assert json.loads(first[0])["code"] == "viewer_lagging" and json.loads(first[0])["n_dropped"] == 2
        assert first[1] == "2"
        assert await v.next_messages() == ["3"]
    asyncio.run(main())


def test_publish_reaches_every_viewer_and_a_stuck_one_does_not_block(tmp_path):
    async def main():
        hub = LiveHub(data_dir=tmp_path, viewer_queue_messages=10)
        fast, stuck = hub.add_viewer(1), hub.add_viewer(1)
        other = hub.add_viewer(2)
        got = []

        async def consume():
            while len(got) < 1000:
                got.extend(await fast.next_messages())

        task = asyncio.create_task(consume())
        for i in range(1000):
            hub.publish(1, str(i))  # synchronous: cannot wait for anyone
            if i % 5 == 0:
                await asyncio.sleep(0)
        await asyncio.wait_for(task, 5)
        assert got == [str(i) for i in range(1000)]  # the fast viewer lost nothing
        assert stuck.queue.qsize() == 10 and stuck.dropped == 990
        assert other.queue.empty()
        hub.remove_viewer(1, stuck)
        assert hub.n_viewers(1) == 1
    asyncio.run(main())

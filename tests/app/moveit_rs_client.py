"""MoveIt's side on rosbridge-server-rs, for test_moveit_relay_strict.py: a roslibpy client (run by
the server's own venv: ``python moveit_rs_client.py PORT SECONDS PLANS_JSON``) that advertises the
display topic as ``moveit_msgs/DisplayTrajectory``, subscribes to the relay's verdict
(``std_msgs/String``) and retimed (``trajectory_msgs/JointTrajectory``) topics, and publishes the
plans of PLANS_JSON in turn, as MoveIt publishes each plan it makes.

PLANS_JSON: ``{"display_topic", "verdict_topic", "retimed_topic", "plans": [{"msg", "error"}]}``.
A plan is published again every ``REPUBLISH_S`` until its answer arrives (a verdict, received
after its first publish, with ``error`` set or not as the plan's ``error`` says): the server's
publisher and the relay's subscription find each other by DDS discovery, which takes a moment,
and a plan published before that is lost. When the last plan is answered (or SECONDS are up) it
prints, as one JSON line, how often each plan was published, the verdicts (parsed) and the
retimed trajectories it got, in the order they came, and the server's ``status`` messages to it
(its errors about our operations)."""

import json
import sys
import time

import roslibpy

REPUBLISH_S = 1.0
SETTLE_S = 0.5  # after the last answer: a trajectory sent with it still comes


def _answered(verdicts: list[dict], error: bool) -> bool:
    """One of ``verdicts`` answers a plan: an error where ``error``, else not."""
    return any(bool(v["error"]) == error for v in verdicts)


def main() -> None:
    port, seconds = int(sys.argv[1]), float(sys.argv[2])
    with open(sys.argv[3]) as f:
        spec = json.load(f)
    ros = roslibpy.Ros(host="127.0.0.1", port=port)
    ros.run()
    statuses: list[dict] = []
    # roslibpy 2.1 has no handler for op "status" (a placeholder: it raises on one): record them
    ros.factory.on_ready(lambda proto: proto._message_handlers.update(status=statuses.append))
    display = roslibpy.Topic(ros, spec["display_topic"], "moveit_msgs/DisplayTrajectory")
    display.advertise()
    verdicts: list[dict] = []
    retimed: list[dict] = []
    roslibpy.Topic(ros, spec["verdict_topic"], "std_msgs/String").subscribe(
        lambda m: verdicts.append(json.loads(m["data"])))
    roslibpy.Topic(ros, spec["retimed_topic"], "trajectory_msgs/JointTrajectory").subscribe(
        retimed.append)
    t_end = time.time() + seconds
    published = []
    for plan in spec["plans"]:
        before, count, last = len(verdicts), 0, 0.0
        while not _answered(verdicts[before:], plan["error"]) and time.time() < t_end:
            if time.time() - last >= REPUBLISH_S:
                display.publish(roslibpy.Message(plan["msg"]))
                count, last = count + 1, time.time()
            time.sleep(0.02)
        published.append(count)
    time.sleep(SETTLE_S)
    print(json.dumps({"published": published, "verdicts": verdicts, "retimed": retimed,
                      "status": [dict(s) for s in statuses]}),
          flush=True)
    ros.terminate()


if __name__ == "__main__":
    main()

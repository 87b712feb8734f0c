"""A Python client of roam's learner, built only from proto/roam.proto.

tests/tests/python_client.rs compiles roam.proto with protoc from grpcio-tools into
a temporary folder, starts a real learner with a bearer token and runs this script
against it. The script does what any non-Rust actor or inference server would do
over gRPC, and prints one JSON object on stdout for the Rust test to check:

- push: a Learner.Push client stream of BATCHES TransitionBatch messages (the token
  in the `authorization: Bearer <token>` metadata); the PushSummary it answers;
- weights: the first message of the Learner.Weights server stream (version, each
  tensor's name, shape and length, whether every value is finite);
- wrong_token: the status code of Push and of Weights called with another token.

Usage: learner_client.py STUBS_DIR HOST:PORT TOKEN OBS_DIM ACT_DIM
"""

import json
import math
import sys

import grpc

BATCHES = 3
COUNT = 8  # transitions per batch; each batch ends one (truncated) episode
TIMEOUT_S = 60.0


def transition_batch(pb, seq, obs_dim, act_dim):
    """COUNT in-range transitions of actor 0, the last one ending an episode by timeout."""
    report = pb.EpisodeReport(
        actor_id=0,
        env_index=0,
        episode_return=0.0,
        length=COUNT,
        outcome=pb.EPISODE_OUTCOME_TIMEOUT,
        policy_version=0,
    )
    return pb.TransitionBatch(
        actor_id=0,
        seq=seq,
        obs_dim=obs_dim,
        act_dim=act_dim,
        count=COUNT,
        policy_version=0,
        obs=[0.1] * (COUNT * obs_dim),
        actions=[0.0] * (COUNT * act_dim),
        rewards=[0.0] * COUNT,
        next_obs=[0.1] * (COUNT * obs_dim),
        terminated=[False] * COUNT,
        truncated=[False] * (COUNT - 1) + [True],
        episodes=[report],
    )


def push(pb, stub, token, obs_dim, act_dim):
    batches = (transition_batch(pb, seq, obs_dim, act_dim) for seq in range(1, BATCHES + 1))
    summary = stub.Push(batches, metadata=bearer(token), timeout=TIMEOUT_S)
    return {
        "batches": summary.batches,
        "transitions": summary.transitions,
        "episodes": summary.episodes,
        "rejected": summary.rejected,
    }


def first_weights(pb, stub, token):
    stream = stub.Weights(pb.WeightsRequest(have_version=0), metadata=bearer(token), timeout=TIMEOUT_S)
    try:
        weights = next(stream)
    finally:
        stream.cancel()
    return {
        "version": weights.version,
        "tensors": [
            {
                "name": t.name,
                "shape": list(t.shape),
                "len": len(t.data),
                "finite": all(math.isfinite(x) for x in t.data),
            }
            for t in weights.tensors
        ],
    }


def refused_code(call):
    """The status code of a call that must fail, or "OK" if it did not."""
    try:
        call()
    except grpc.RpcError as e:
        return e.code().name
    return "OK"


def wrong_token(pb, stub, obs_dim, act_dim):
    wrong = "not-the-run-token"
    return {
        "push": refused_code(lambda: push(pb, stub, wrong, obs_dim, act_dim)),
        "weights": refused_code(lambda: first_weights(pb, stub, wrong)),
    }


def bearer(token):
    return (("authorization", "Bearer " + token),)


def main():
    stubs, addr, token, obs_dim, act_dim = sys.argv[1:]
    sys.path.insert(0, stubs)
    import roam_pb2 as pb
    import roam_pb2_grpc as pb_grpc

    obs_dim, act_dim = int(obs_dim), int(act_dim)
    with grpc.insecure_channel(addr) as channel:
        grpc.channel_ready_future(channel).result(timeout=TIMEOUT_S)
        stub = pb_grpc.LearnerStub(channel)
        report = {
            "wrong_token": wrong_token(pb, stub, obs_dim, act_dim),
            "push": push(pb, stub, token, obs_dim, act_dim),
            "weights": first_weights(pb, stub, token),
        }
    print(json.dumps(report))


if __name__ == "__main__":
    main()

"""A queue of their own for LAMMPS' jobs (RUNOUT_MPI_QUEUE): the API (`runout serve
--no-worker`, RUNOUT_LAMMPS_RANKS=2) sends a run.engine "lammps" job there over the real
Redis at 127.0.0.1:6379, a plain Celery worker (`runout worker`) runs a plain job submitted
after it and never takes it, and an MPI worker (`runout worker --mpi`) runs it on 2 ranks;
an MPI worker refuses to start without the extra; of an ensemble only the run on LAMMPS is
routed there."""

from __future__ import annotations

import uuid

import pytest
from service_support import REDIS_URL, ServiceProcesses, redis_answers, start_cli, tiny_request, wait_until, watch

from runout.engines import lammps

needs_extra = pytest.mark.skipif(not lammps.available(), reason=f"the lammps extra is not installed ({lammps.EXTRA})")


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    if not redis_answers():
        pytest.skip(f"Redis does not answer at {REDIS_URL}")
    tag = uuid.uuid4().hex[:10]
    env = {"RUNOUT_BROKER_URL": REDIS_URL, "RUNOUT_QUEUE_NAME": f"runout-test-{tag}",
           "RUNOUT_MPI_QUEUE": f"runout-test-mpi-{tag}", "RUNOUT_LAMMPS_RANKS": "2"}
    processes = ServiceProcesses(tmp_path_factory.mktemp("mpi-queue") / ".runout", env, serve_args=["--no-worker"],
                                 worker=True).start()
    yield processes
    processes.stop()


def waiting(queue: str) -> int:
    """Messages waiting in a Celery queue on Redis (kombu keeps each queue as a list of its name)."""
    import redis

    return int(redis.Redis.from_url(REDIS_URL).llen(queue))


@pytest.mark.slow
@needs_extra
def test_a_lammps_job_waits_for_an_mpi_worker_and_runs_there(service):
    env = service.env
    body = tiny_request(end_time_s=0.1)
    body["run"].update(engine="lammps", mpi_ranks=2)
    with service.client() as client:
        job = client.submit(body)
        assert job["cost"]["mpi_ranks"] == 2
        wait_until(lambda: waiting(env["RUNOUT_MPI_QUEUE"]) == 1, 30, 0.1, what="the job's message on the MPI queue")
        # the plain worker's token for a later plain job claims within its queue: the older LAMMPS job stays
        plain = client.submit(tiny_request(end_time_s=0.05))
        assert plain["cost"]["mpi_ranks"] == 0
        assert watch(client, plain["id"], timeout_s=240)[-1]["state"] == "succeeded", service.log_tail()
        assert client.get(job["id"])["state"] == "queued"
        assert waiting(env["RUNOUT_MPI_QUEUE"]) == 1 and waiting(env["RUNOUT_QUEUE_NAME"]) == 0

        service.processes["mpi-worker"] = start_cli(["worker", "--mpi", "--concurrency", "1"], env, service.log)
        seen = watch(client, job["id"], timeout_s=300)
        assert seen[-1]["state"] == "succeeded", service.log_tail()
        result = client.result(job["id"])
        assert result["engine"]["name"] == "lammps" and result["engine"]["mpi_ranks"] == 2
        assert waiting(env["RUNOUT_MPI_QUEUE"]) == 0


def test_an_mpi_worker_without_the_extra_refuses_to_start(monkeypatch, capsys):
    from runout.interfaces import cli_service

    monkeypatch.setattr(lammps, "available", lambda: False)  # the extra IS installed here: told otherwise
    monkeypatch.setenv("RUNOUT_BROKER_URL", REDIS_URL)  # not contacted: the worker stops before
    assert cli_service.cmd_worker(type("Args", (), {"mpi": True, "concurrency": None, "log_level": "info"})()) == 2
    assert 'pip install "runout[lammps]"' in capsys.readouterr().err


def test_of_an_ensemble_only_the_run_on_lammps_goes_to_the_mpi_queue():
    """service.families.run_children: a cross-check's child carries the estimate's mpi_ranks,
    the runs on runout's engine 0 (worker.celery_app.queue_of routes by it)."""
    from api_schemas import SimulationRequest
    from service.families import run_children
    from service.settings import Settings
    from worker.celery_app import queue_of

    body = tiny_request()
    body["run"].update(cross_check=True, seeds=[2], mpi_ranks=2)
    children = run_children(SimulationRequest.model_validate(body),
                            {"particle_steps": 1, "estimated_wall_time_s": 1.0, "mpi_ranks": 2})
    assert [(cost["run"]["kind"], cost["mpi_ranks"]) for _, cost in children] == \
        [("main", 0), ("ensemble", 0), ("cross_check", 2), ("protocol_matched", 0)]
    settings = Settings(mpi_queue="lammps-jobs")
    assert [queue_of(settings, cost) for _, cost in children] == ["runout", "runout", "lammps-jobs", "runout"]


def test_a_cross_check_is_priced_run_by_run_at_each_engines_cost():
    """service.cost: a cross-check's estimate takes LAMMPS' cost per particle-step
    (runout.engines.lammps.COST_PER_CORE) for the one run LAMMPS steps and ours for the
    others (main, seeds, the protocol-matched run), and its children share the time by it; a
    run wholly on LAMMPS costs COST_PER_CORE times ours, as before."""
    from api_schemas import SimulationRequest
    from runout.engines.lammps import COST_PER_CORE
    from service.cost import estimate, run_cost_weights
    from service.families import run_children
    from service.settings import Settings

    settings = Settings()
    plain = tiny_request()
    ours = estimate(SimulationRequest.model_validate(plain), settings)
    body = tiny_request()
    body["run"].update(cross_check=True, seeds=[2])
    checked = SimulationRequest.model_validate(body)
    assert run_cost_weights(checked) == [1.0, 1.0, COST_PER_CORE, 1.0]
    cost = estimate(checked, settings)
    per_run = (ours.estimated_wall_time_s - settings.fixed_cost_s)  # one run of ours, stepping only
    assert cost.estimated_wall_time_s - settings.fixed_cost_s == pytest.approx(per_run * (3 + COST_PER_CORE), rel=1e-9)
    children = run_children(checked, cost.as_dict())
    times = [c["estimated_wall_time_s"] for _, c in children]
    assert times[2] == pytest.approx(COST_PER_CORE * times[0]) and times[0] == times[1] == times[3]
    assert sum(times) == pytest.approx(cost.estimated_wall_time_s)
    lammps = dict(plain, run={**plain["run"], "engine": "lammps"})
    alone = estimate(SimulationRequest.model_validate(lammps), settings)
    assert alone.estimated_wall_time_s - settings.fixed_cost_s == pytest.approx(per_run * COST_PER_CORE, rel=1e-12)

"""The local cluster of `kbem batch` talks TLS with temporary credentials: another local user, who can reach
its ports on 127.0.0.1, cannot connect to it and so cannot run code as the user of the batch."""

import asyncio

import pytest

from pipelines.batch import _local_cluster


async def _identity(address, security=None):
    """Connect as a Dask client would and ask the scheduler who it is."""
    from distributed.comm import connect

    kwargs = security.get_connection_args("client") if security is not None else {}
    comm = await connect(address, timeout=5, **kwargs)
    try:
        await comm.write({"op": "identity", "reply": True})
        return await comm.read()
    finally:
        comm.abort()


def test_the_local_cluster_refuses_clients_without_its_credentials():
    from distributed.client import _get_global_client
    from distributed.security import Security

    cluster = _local_cluster(1, allowed_failures=0)
    try:
        address = cluster.scheduler_address
        assert address.startswith("tls://127.0.0.1:")
        # the batch's own credentials: a scheduler answers
        assert asyncio.run(_identity(address, cluster.security))["type"] == "Scheduler"
        with pytest.raises(TypeError, match="TLS expects a `ssl_context`"):  # no credentials at all
            asyncio.run(_identity(address))
        with pytest.raises(OSError):  # plain TCP to the TLS port
            asyncio.run(_identity(address.replace("tls://", "tcp://")))
        with pytest.raises(OSError, match="TLS certificate does not match"):  # credentials of its own
            asyncio.run(_identity(address, Security.temporary()))
    finally:
        cluster.close()
    assert _get_global_client() is None  # nothing of this test left as dask's default client

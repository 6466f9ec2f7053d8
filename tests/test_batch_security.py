"""The local cluster of `kbem batch` talks TLS with temporary credentials: another local user, who can reach
its ports on 127.0.0.1, cannot connect to it and so cannot run code as the user of the batch."""

import pytest

from pipelines.batch import _local_cluster


def test_the_local_cluster_refuses_clients_without_its_credentials():
    from distributed import Client
    from distributed.security import Security

    cluster = _local_cluster(1, allowed_failures=0)
    try:
        address = cluster.scheduler_address
        assert address.startswith("tls://127.0.0.1:")
        # set_as_default=False: a Client that fails to connect would otherwise leave dask's global scheduler
        # set to "dask.distributed", and every later xarray.to_netcdf in the session fails for want of a Client
        with Client(cluster, security=cluster.security, set_as_default=False) as client:  # the batch's own client
            assert client.submit(pow, 2, 10).result() == 1024
        with pytest.raises(Exception, match="TLS expects a `ssl_context`"):  # no credentials at all
            Client(address, timeout="5s", set_as_default=False)
        with pytest.raises(OSError):  # plain TCP to the TLS port
            Client(address.replace("tls://", "tcp://"), timeout="5s", set_as_default=False)
        with pytest.raises(OSError, match="TLS certificate does not match"):  # credentials of its own
            Client(address, security=Security.temporary(), timeout="5s", set_as_default=False)
    finally:
        cluster.close()

"""Ray, for the commands that can spread their work over a cluster (``--ray-address``)."""

from __future__ import annotations


def init_ray(address: str):
    """The ``ray`` module, connected to ``address`` (``local``: a cluster started in this process).

    Ray is optional (``pip install 'gpd_viz[ray]'``): without it, and for a cluster it cannot reach or join,
    this raises ValueError, which the command lines report as a usage error.
    """
    try:
        import ray
    except ImportError:
        raise ValueError("--ray-address: Ray is not installed; pip install 'gpd_viz[ray]'") from None
    try:
        ray.init(
            address=None if address == "local" else address,
            ignore_reinit_error=True,
            log_to_driver=False,
            include_dashboard=False,
        )
    except ConnectionError as e:  # no cluster there, or one that refuses us (ray's AuthenticationError is one)
        raise ValueError(f"--ray-address {address}: cannot connect ({' '.join(str(e).split())})") from None
    return ray

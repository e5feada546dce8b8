"""The service's runtime, split by job: the loop's thread around
:class:`sims.closed_loop.ClosedLoop` (:mod:`~app.runtime.service`), the obstacle book
(:mod:`~app.runtime.obstacle_book`), frames and records (:mod:`~app.runtime.publisher`), and
payload, reset and trajectory check (:mod:`~app.runtime.cargo`)."""

from sloshless.app.runtime.service import Runtime

__all__ = ["Runtime"]

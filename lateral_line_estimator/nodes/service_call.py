"""
Call a node's service from another process, sending the request again when no answer comes.

``Client.wait_for_service`` returns once the client's request can reach the server, but
the server's response writer may not have discovered the client's response reader yet.
Fast DDS then waits 100 ms and drops the response; the server logs ``failed to send
response (timeout): client will not receive response`` (ros2/rmw_fastrtps#842). On a
loaded host discovery can take longer than that, so the first answer to a client that
has only just appeared can be lost for good. The requests this is for (the parameter
services, the estimator's ``tare``) may safely be sent twice.
"""

#: Seconds a request waits for its answer before it is sent again.
RESEND_AFTER_S = 3.0


def call(executor, client, request, timeout_s=30.0, resend_after_s=RESEND_AFTER_S):
    """
    Return the first response to ``request``, or None when none came in ``timeout_s``.

    Waits up to ``timeout_s`` s for the service, then sends ``request`` and spins
    ``executor`` (which holds ``client``'s node) until an answer arrives, sending the
    request again every ``resend_after_s`` s, within ``timeout_s`` s in all.
    """
    if not client.wait_for_service(timeout_sec=timeout_s):
        return None
    futures = []
    for _ in range(max(1, round(timeout_s / resend_after_s))):
        futures.append(client.call_async(request))
        executor.spin_until_future_complete(futures[-1], timeout_sec=resend_after_s)
        for future in futures:
            if future.done():
                return future.result()
    return None

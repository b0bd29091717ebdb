"""
Two repairs to rclpy's managed (lifecycle) node in these wheels.

- A ``change_state`` request for a transition the current state does not have
  (``activate`` while unconfigured, say) raises out of the service callback and ends the
  node (ros2/rclpy#1209). rclcpp and later rclpy answer it with ``success: false``, as
  ``ros2 lifecycle set`` expects; :func:`guard_change_state` makes the node do so.
- ``destroy_node`` leaves the node's state machine alive, and the state machine holds the
  rcl node. The node, and with the context's last node its DDS participant, then lives on
  until the garbage collector reaches the state machine, at a moment nobody chose: in a
  process that runs other participants, Fast DDS can deadlock deleting a participant
  while discovery runs between them. :func:`destroy_state_machine` ends it with the node.
"""

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy


def guard_change_state(node, log):
    """
    Make ``node``'s ``change_state`` service answer an impossible transition with failure.

    :param log: called with the reason of each refused request.
    """
    service = node._service_change_state
    answer = service.callback

    def guarded(request, response):
        try:
            return answer(request, response)
        except _rclpy.RCLError as exc:
            state = node._state_machine.current_state[1]
            log(f'refused lifecycle transition {request.transition.id} '
                f'{request.transition.label!r} from {state}: {exc}')
            response.success = False
            return response
    service.callback = guarded


def destroy_state_machine(node):
    """Destroy ``node``'s lifecycle state machine; call it after ``destroy_node``."""
    node._state_machine.destroy_when_not_in_use()

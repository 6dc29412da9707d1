"""The conversations between processes, one module each, holding both sides of every message.

* ``a3c2.protocol.training``: workers, the parameter server and ``a3c2 status``
  (``ps/update``, ``ps/params``, ``ps/status``, ``stats/<worker>``);
* ``a3c2.protocol.control``: the run's ``ctl/stop``, which training and deployment both obey;
* ``deploy.messages``: the deployed world and its agents (spoken only inside ``deploy``).

All of them are ``a3c2.wire`` messages and read their fields with ``a3c2.wire``'s readers, so a
payload is refused the same way wherever it arrives. docs/PROTOCOL.md describes every field.
"""

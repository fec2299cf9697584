"""The data contracts of riotlog: channel names and schemas, table names and Arrow schemas.

Every topic, schema name, table name and unit is named in :mod:`riotlog.schemas.names`;
the Arrow schemas of the lake's tables are in :mod:`riotlog.schemas.tables`; the protobuf
schemas of the channels are in :mod:`riotlog.schemas.channels`; ``run.json``'s record is in
:mod:`riotlog.schemas.runinfo`.
"""

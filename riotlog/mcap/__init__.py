"""MCAP bytes: MCAP's records and protobuf's wire format, bulk encoding, the log writer and
the one CRC-checked reader.

Nothing here knows what a sequence or a lake is: these modules turn columns into MCAP
records and MCAP files back into records.
"""

"""Results out: XDMF time series for ParaView, CSV curves, written as the run goes."""

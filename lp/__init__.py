"""lp: photogrammetric least-squares adjustment toolkit."""

"""Issue 14, finding 5: a redrawn default heatmap is one file, listed and embedded once."""

from swashlab.design.robustness.sweep import plot_files


def test_a_plot_under_two_keys_is_listed_once_in_order():
    summary = {
        "files": {
            "plots": {
                "histograms": "histograms.png",
                "heatmap": "heatmap_x_R.peak_db.png",
                "heatmap x_R.peak_db": "heatmap_x_R.peak_db.png",
                "heatmap x_R.bandwidth_hz": "heatmap_x_R.bandwidth_hz.png",
            }
        }
    }
    assert plot_files(summary) == [
        "histograms.png",
        "heatmap_x_R.peak_db.png",
        "heatmap_x_R.bandwidth_hz.png",
    ]
    assert plot_files({"files": {}}) == []

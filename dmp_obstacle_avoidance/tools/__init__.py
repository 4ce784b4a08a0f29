"""What users run: the ``dmp-oa`` CLI, the three-node system run and its
supervisor, evaluation reports, plots and the rosbag importer. Nothing in the
package imports this folder."""

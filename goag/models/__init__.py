"""The two networks of goag (the contact CVAE and the PointNet++ links mapper) and their checkpoints."""

from .cvae import CVAE as CVAE
from .cvae import CVAEConfig as CVAEConfig
from .cvae import CVAELoss as CVAELoss
from .cvae import CVAEOutput as CVAEOutput
from .cvae import Diversity as Diversity
from .cvae import contact_iou as contact_iou
from .cvae import cvae_loss as cvae_loss
from .cvae import kl_divergence as kl_divergence
from .cvae import num_parameters as num_parameters
from .cvae import sample_diversity as sample_diversity
from .cvae import weighted_recon_loss as weighted_recon_loss
from .links_mapper import ContactSelection as ContactSelection
from .links_mapper import LinksMapper as LinksMapper
from .links_mapper import LinksMapperConfig as LinksMapperConfig
from .links_mapper import LinksMapperLoss as LinksMapperLoss
from .links_mapper import ball_query as ball_query
from .links_mapper import farthest_point_sampling as farthest_point_sampling
from .links_mapper import links_mapper_loss as links_mapper_loss
from .links_mapper import select_contact_points as select_contact_points
